"""Root locus of the FTIC loop over each gain (thesis Sec. 4.1.3, Fig. 4.4), and gain thresholds.

Two loops: ``ideal`` is Lambda(s) of Eq. (4.14) (ideal position control, contact ke); ``plant``
closes FTIC around the identified plant Pn (Eq. 4.23), servo and contact damping included, which
is what the unit really has. Computing here, drawing in ``report``-style helpers of the CLI.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..model import loops

GAIN_NAMES = ("ki", "kd", "kp", "eta")


def poles(gains, ke: float, loop: str = "ideal") -> np.ndarray:
    if loop == "ideal":
        return np.roots(loops.characteristic_polynomial(gains, ke))
    if loop == "plant":
        return loops.closed_loop_poles(gains)
    raise ValueError(f"loop must be 'ideal' or 'plant', got {loop!r}")


def locus(gains, name: str, values, ke: float, loop: str = "ideal") -> np.ndarray:
    """Closed-loop poles (len(values), n) as gain ``name`` sweeps ``values``."""
    if name not in GAIN_NAMES:
        raise ValueError(f"gain must be one of {GAIN_NAMES}, got {name!r}")
    return np.array([np.sort_complex(poles(dataclasses.replace(gains, **{name: float(v)}), ke, loop))
                     for v in values])


def is_stable(gains, ke: float, loop: str = "ideal") -> bool:
    if loop == "ideal":
        return loops.routh_hurwitz(loops.characteristic_polynomial(gains, ke))["stable"]
    return bool(np.all(poles(gains, ke, loop).real < 0))


def stability_threshold(gains, name: str, ke: float, loop: str = "ideal", hi: float = 1e6,
                        rtol: float = 1e-4) -> float:
    """Smallest value of gain ``name`` (others fixed) at which the loop loses stability (bisection).

    Returns inf if it stays stable up to ``hi``; NaN if it is already unstable at the current value."""
    lo = getattr(gains, name)
    if not is_stable(gains, ke, loop):
        return float("nan")
    test = lambda v: is_stable(dataclasses.replace(gains, **{name: v}), ke, loop)
    if test(hi):
        return float("inf")
    lo = max(lo, 1e-9)
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi) if hi / lo > 10 else 0.5 * (lo + hi)
        lo, hi = (mid, hi) if test(mid) else (lo, mid)
    return float(hi)


def dominant_damping(gains, ke: float, loop: str = "ideal") -> dict:
    """Damping ratio, natural frequency and step overshoot (%) of the dominant (slowest) pole pair.

    A dominant real pole gives zeta = 1 and no overshoot."""
    p = poles(gains, ke, loop)
    slowest = p[np.argmax(p.real)]
    wn = abs(slowest)
    zeta = -slowest.real / wn if wn > 0 else 1.0
    overshoot = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)) if zeta < 1 else 0.0
    return {"zeta": float(zeta), "wn": float(wn), "overshoot_percent": float(overshoot), "pole": complex(slowest)}
