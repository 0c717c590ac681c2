"""Force-tracking metrics of Ch. 5: the thesis's max-min and STD, plus settling, overshoot and
steady-state error, per side (``left`` = side 1, ``right`` = side 2) and combined (``both``:
the two sides' samples pooled). All over the window [start, end] of the run: the thesis's (from the
disturbance's start) or, for a wall of sines, the steady state (``steady_window``).
"""

from __future__ import annotations

import math

import numpy as np


def _in_window(t, force, window):
    """(t, force (n, 2)) of the samples in ``window`` (its ends within 1e-9 s)."""
    t = np.asarray(t, float)
    force = np.asarray(force, float).reshape(len(t), -1)
    start, end = window
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    if keep.sum() < 2:
        raise ValueError(f"metrics window {window} holds fewer than two samples")
    return t[keep], force[keep]


def _spread(f) -> dict:
    return {"max_min": float(f.max() - f.min()), "std": float(f.std())}


def force_spread(t, force, window) -> dict:
    """max_min and std of both sides pooled, as ``force_metrics`` computes them (the same
    operations on the same samples), without its other metrics: what a sweep keeps."""
    return _spread(_in_window(t, force, window)[1][:, [0, 1]])


def force_metrics(t, force, reference: float, window, band: float = 0.5, final_span: float = 1.0) -> dict:
    """Metrics of a (N, 2) force record against a constant reference.

    max_min (N), std (N), overshoot (N above the reference, peak), settling_time (s from the
    window start until |F - F_ref| stays below ``band``; NaN if never), steady_state_error (mean
    F_ref - F over the last ``final_span`` s). Keys: ``<metric>`` for both sides pooled and
    ``<metric>_left`` / ``<metric>_right``.
    """
    tw, fw = _in_window(t, force, window)
    start = window[0]
    out = {}
    for name, cols in (("", [0, 1]), ("_left", [0]), ("_right", [1])):
        f = fw[:, cols]
        err = np.abs(f - reference).max(axis=1)
        outside = np.where(err > band)[0]
        settled = tw[outside[-1] + 1] - start if outside.size and outside[-1] + 1 < len(tw) else \
            (0.0 if not outside.size else float("nan"))
        tail = tw >= tw[-1] - final_span
        out.update({f"{key}{name}": value for key, value in _spread(f).items()})
        out[f"overshoot{name}"] = float(max(f.max() - reference, 0.0))
        out[f"settling_time{name}"] = float(settled)
        out[f"steady_state_error{name}"] = float(np.mean(reference - f[tail]))
    return out


STEADY_TRANSIENT = 5.0   # s: at least this long after the wall starts before the steady state (thesis-sim's slowest root is -0.41 1/s)


def steady_window(components, duration: float, transient: float = STEADY_TRANSIENT):
    """(start, end) of the steady state of a run whose wall holds only sines (``components``: the
    scenario's wall): the last whole periods of the slowest sine that fit after the latest start
    plus the longer of ``transient`` and one period; None for any other wall (a step's cells are
    its transient) or when not one whole period fits."""
    sines = [c for c in components if c.kind != "sine" or c.amplitude != 0]
    if not sines or any(c.kind != "sine" or (c.stop is not None and c.stop < duration) for c in sines):
        return None
    period = 1.0 / min(c.frequency for c in sines)
    start = max(c.start for c in sines) + max(transient, period)
    periods = math.floor((duration - start) / period + 1e-9)
    return (duration - periods * period, duration) if periods >= 1 else None
