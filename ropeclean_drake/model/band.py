"""The FTIC loop over many plants of the band at once (rows of ``model.polynomials``): stability
verdicts and margins, for the tuner's screen and certificates, which ask them of a few hundred
plants per candidate. Each is the one-plant function of ``model.loops`` row by row: a test holds
them equal."""

from __future__ import annotations

import numpy as np

from . import polynomials
from .dob import DobConfig
from .loops import loop_polynomials


def loops_stable(gains, Np, Dp, dob: DobConfig | None = None) -> np.ndarray:
    """Per plant (rows of ``loops.plant_rows``), whether the loop of ``loops.loop_polynomials`` is
    stable (``polynomials.hurwitz``: the verdict of ``loops.loop_stable``)."""
    return polynomials.hurwitz(loop_polynomials(gains, Np, Dp, dob))


def _jw(p) -> tuple:
    """(real, imaginary) parts of p(jw) as polynomials in w (rows)."""
    powers = 1j ** np.arange(p.shape[-1] - 1, -1, -1)
    return (p * powers.real), (p * powers.imag)


def _positive_real_roots(p, strict: bool) -> np.ndarray:
    w = np.roots(p)
    w = np.real(w[np.isreal(w)])
    return w[w > 0] if strict else w[w >= 0]


def margins(num, den) -> dict:
    """Per loop L = num/den (rows), python-control's ``margin``: the gain margin (abs) at the phase
    crossover whose gain is nearest 1 (inf if none) and the phase margin (deg) of least magnitude at
    a gain crossover (inf if none), with their frequencies (rad/s), from the roots of
    Im L(jw) = 0 and |num(jw)|^2 = |den(jw)|^2 (as ``loops.margins``, which calls it)."""
    nr, ni = _jw(num)
    dr, di = _jw(den)
    mul = polynomials.multiply
    crossing = polynomials.subtract(mul(ni, dr), mul(nr, di))
    magnitude = polynomials.subtract(polynomials.add(mul(nr, nr), mul(ni, ni)), polynomials.add(mul(dr, dr), mul(di, di)))
    out = {k: np.full(len(num), v) for k, v in (("gain_margin", np.inf), ("phase_margin_deg", np.inf),
                                                 ("w_phase_crossover", np.nan), ("w_gain_crossover", np.nan))}
    with np.errstate(all="ignore"):   # |L| = 0 or a pole on the axis: inf, as python-control reads it
        for n in range(len(num)):
            value = lambda w: polynomials.evaluate(num[n], 1j * w) / polynomials.evaluate(den[n], 1j * w)  # noqa: E731
            w180 = _positive_real_roots(np.trim_zeros(crossing[n], "f"), strict=False)
            resp = value(w180)
            keep = (resp.real < 0) | ((resp.real == 0) & (resp.imag <= 0))   # numpy's complex <= 0
            w180, resp = np.sort(w180[keep]), resp[keep][np.argsort(w180[keep])]
            gm = 1.0 / np.abs(resp)
            if gm.size and not np.isinf(gm).all():
                k = np.flatnonzero(np.abs(np.log(gm)) == np.min(np.abs(np.log(gm))))[0]
                out["gain_margin"][n], out["w_phase_crossover"][n] = gm[k], w180[k]
            wc = np.sort(_positive_real_roots(np.trim_zeros(magnitude[n], "f"), strict=True))
            if wc.size:
                pm = np.remainder(np.angle(value(wc), deg=True), 360.0) - 180.0
                k = np.flatnonzero(np.abs(pm) == np.min(np.abs(pm)))[0]
                out["phase_margin_deg"][n], out["w_gain_crossover"][n] = pm[k], wc[k]
    return out
