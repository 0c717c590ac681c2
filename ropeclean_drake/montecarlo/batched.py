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


def step(A, B, f0, x, u) -> np.ndarray:
    """x' = A x + B u + f0 for every draw: A (N, n, n), B (N, n, m), f0 (N, n), x (N, n), u (N, m)."""
    return np.einsum("kij,kj->ki", A, x) + np.einsum("kij,kj->ki", B, u) + f0


def output(C, D, y0, x, u) -> np.ndarray:
    """y = C x + D u + y0 for every draw."""
    return np.einsum("kij,kj->ki", C, x) + np.einsum("kij,kj->ki", D, u) + y0
