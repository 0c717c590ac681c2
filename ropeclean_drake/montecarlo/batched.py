"""The batched engine's linear stages: many draws' affine systems, stacked.

Each draw's matrices come from the same functions the Drake diagram's ``AffineSystem``s are built
from (``station.linear.plant_matrices``, ``control.dob.dob_estimator_matrices``), stacked along a
leading draw axis. A discrete ``AffineSystem`` updates x' = A x + B u + f0 and outputs
y = C x + D u + y0; ``Affine`` holds the stacked matrices in the form the fused loop writes its
products from (``montecarlo.fused``: each row summed in Eigen's order)."""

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
    by every draw; summed as Eigen's matrix-vector product sums (each row over the columns in turn,
    from zero, each product rounded before it is added, no fused multiply-add), so that a draw's
    value is Drake's ``AffineSystem``'s to the last bit. A matrix zero in every draw adds nothing,
    as Drake's ``AffineSystem`` skips it. A shared matrix skips its zero entries: adding 0 x changes
    nothing while x is finite (the DOB's inputs: the sanitised force change and the applied
    correction)."""

    def __init__(self, M):
        M = np.asarray(M, float)
        if M.ndim == 3 and bool(np.all(M == M[:1])):
            M = M[0]
        self.rows = M.shape[-2]
        self.zero = not np.any(M)
        self.shared = M.ndim == 2
        if self.shared:
            rows, cols = np.nonzero(M)   # row-major: each row's entries in column order
            self.row_start = np.searchsorted(rows, np.arange(self.rows + 1)).astype(np.int64)
            self.cols, self.values = cols.astype(np.int64), M[rows, cols].copy()
        else:
            self.M = np.ascontiguousarray(M)


class Affine:
    """A discrete ``AffineSystem`` of many draws (``stack``ed (A, B, f0, C, D, y0, ...)), in its own
    order: x' = (f0 + A x) + B u and y = (y0 + C x) + D u; signals (size, N)."""

    def __init__(self, matrices):
        A, B, f0, C, D, y0 = matrices[:6]
        self.f0, self.y0 = (np.asarray(v, float).T if np.ndim(v) == 2 else np.asarray(v, float)[:, None]
                            for v in (f0, y0))
        self.A, self.B, self.C, self.D = Product(A), Product(B), Product(C), Product(D)
