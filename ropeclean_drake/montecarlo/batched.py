"""The batched engine's linear stages: many draws' affine systems stepped as one array operation.

Each draw's matrices come from the same functions the Drake diagram's ``AffineSystem``s are built
from (``station.linear.plant_matrices``, ``control.dob.dob_estimator_matrices``), stacked along a
leading draw axis; the laws between them come from ``expressions.vectorized``. A discrete
``AffineSystem`` updates x' = A x + B u + f0 and outputs y = C x + D u + y0; here the same for every
draw at once (``step``, ``output``)."""

from __future__ import annotations

import numpy as np


def stack(per_draw) -> tuple:
    """Draws' matrix tuples ((A, B, f0, C, D, y0, ...) each) as one tuple of arrays with a leading
    draw axis; every draw's matrices must have the same shapes (the same structure of system)."""
    per_draw = list(per_draw)
    if not per_draw:
        raise ValueError("stack: no draw")
    shapes = {tuple(np.shape(m) for m in draw) for draw in per_draw}
    if len(shapes) != 1:
        raise ValueError(f"stack: the draws' systems differ in structure: {sorted(shapes)}")
    return tuple(np.stack([np.asarray(draw[k], float) for draw in per_draw]) for k in range(len(per_draw[0])))


class Product:
    """M v for every draw, signals as (size, N) arrays (one column per draw), M (N, r, c) or shared
    (r, c); summed as Eigen's matrix-vector product sums: column by column, each column's product
    rounded before it is added, no fused multiply-add; so a draw's value is Drake's
    ``AffineSystem``'s to the last bit. Columns zero in every draw add nothing and are skipped."""

    def __init__(self, M):
        M = np.asarray(M, float)
        if M.ndim == 3 and bool(np.all(M == M[:1])):
            M = M[0]
        self.rows = M.shape[-2]
        self.columns = []   # (j, first row, last row + 1, the column's rows there: (rows, 1) shared or (rows, N))
        for j in range(M.shape[-1]):
            column = M[..., j]
            nonzero = np.flatnonzero(np.any(column != 0, axis=0) if column.ndim == 2 else column != 0)
            if nonzero.size:
                lo, hi = int(nonzero[0]), int(nonzero[-1]) + 1
                part = column[lo:hi, None] if column.ndim == 1 else column[:, lo:hi].T
                self.columns.append((j, lo, hi, np.ascontiguousarray(part)))

    def plus(self, start, v) -> np.ndarray:
        """start + M v; start (r, N) or (r, 1), v (c, N) or c rows (N,)."""
        acc = np.zeros((self.rows, len(v[0])))
        for j, lo, hi, column in self.columns:
            acc[lo:hi] += column * v[j]
        return start + acc


class Affine:
    """A discrete ``AffineSystem`` of many draws (``stack``ed (A, B, f0, C, D, y0, ...)), in its own
    order: x' = (f0 + A x) + B u and y = (y0 + C x) + D u; signals (size, N)."""

    def __init__(self, matrices):
        A, B, f0, C, D, y0 = matrices[:6]
        self.f0, self.y0 = (np.asarray(v, float).T if np.ndim(v) == 2 else np.asarray(v, float)[:, None]
                            for v in (f0, y0))
        self.A, self.B, self.C, self.D = Product(A), Product(B), Product(C), Product(D)

    def step(self, x, u) -> np.ndarray:
        return self.B.plus(self.A.plus(self.f0, x), u)

    def output(self, x, u) -> np.ndarray:
        return self.D.plus(self.C.plus(self.y0, x), u)


def step(A, B, f0, x, u) -> np.ndarray:
    """x' = A x + B u + f0 for every draw: A (N, n, n), B (N, n, m), f0 (N, n), x (N, n), u (N, m)."""
    return Product(B).plus(Product(A).plus(f0.T, x.T), u.T).T


def output(C, D, y0, x, u) -> np.ndarray:
    """y = C x + D u + y0 for every draw."""
    return Product(D).plus(Product(C).plus(y0.T, x.T), u.T).T
