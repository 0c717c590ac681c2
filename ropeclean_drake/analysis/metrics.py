"""Force-tracking metrics of Ch. 5: the thesis's max-min and STD, plus settling, overshoot and
steady-state error, per side (``left`` = side 1, ``right`` = side 2) and combined (``both``:
the two sides' samples pooled). All over the window [start, end] of the run.
"""

from __future__ import annotations

import numpy as np


def force_metrics(t, force, reference: float, window, band: float = 0.5, final_span: float = 1.0) -> dict:
    """Metrics of a (N, 2) force record against a constant reference.

    max_min (N), std (N), overshoot (N above the reference, peak), settling_time (s from the
    window start until |F - F_ref| stays below ``band``; NaN if never), steady_state_error (mean
    F_ref - F over the last ``final_span`` s). Keys: ``<metric>`` for both sides pooled and
    ``<metric>_left`` / ``<metric>_right``.
    """
    t = np.asarray(t, float)
    force = np.asarray(force, float).reshape(len(t), -1)
    start, end = window
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    if keep.sum() < 2:
        raise ValueError(f"metrics window {window} holds fewer than two samples")
    tw, fw = t[keep], force[keep]
    out = {}
    for name, cols in (("", [0, 1]), ("_left", [0]), ("_right", [1])):
        f = fw[:, cols]
        err = np.abs(f - reference).max(axis=1)
        outside = np.where(err > band)[0]
        settled = tw[outside[-1] + 1] - start if outside.size and outside[-1] + 1 < len(tw) else \
            (0.0 if not outside.size else float("nan"))
        tail = tw >= tw[-1] - final_span
        out[f"max_min{name}"] = float(f.max() - f.min())
        out[f"std{name}"] = float(f.std())
        out[f"overshoot{name}"] = float(max(f.max() - reference, 0.0))
        out[f"settling_time{name}"] = float(settled)
        out[f"steady_state_error{name}"] = float(np.mean(reference - f[tail]))
    return out
