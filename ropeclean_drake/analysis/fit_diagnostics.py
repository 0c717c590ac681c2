"""Why a two-pole-one-zero fit (``sysid.fit_two_pole_one_zero``, Sec. 4.2.1.1) should not be
trusted, in words a user can act on: non-physical, ill-conditioned, coefficients that trade
against each other, or a free fit placed outside the band of Eq. (4.23) by the fit's freedom
rather than the data; each points to the frequencies that would pin it or to the thesis's
two-parameter family (``--thesis-family``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .sysid import COEFFICIENTS, TwoPoleOneZero, inside_thesis_band, thesis_nominal_plant


def fit_warnings(freqs_hz, response, model: TwoPoleOneZero, delay: float = 0.0, fixed: dict | None = None,
                 max_relative_std: float = 0.2, max_correlation: float = 0.999,
                 near_nominal: float = 0.05) -> list[str]:
    """Why a fit should not be trusted, in words: non-physical (a coefficient <= 0);
    ill-conditioned (a free coefficient's 1-sigma uncertainty, from the fit's Jacobian and its
    residual, above ``max_relative_std``), with the frequencies that would pin it: around the
    poles, sqrt(a0) / 2 pi, and the zero, b0 / (2 pi b1), of Pn unless the fit's own are sensible;
    coefficients whose estimates correlate beyond ``max_correlation`` (they trade against each
    other); and a free fit whose unpinned coefficient lies outside the band of (4.23) while the data
    are within ``near_nominal`` of Pn at every frequency. Each points to ``--thesis-family``."""
    f = np.asarray(freqs_hz, float)
    H = np.asarray(response, complex) * np.exp(2j * math.pi * f * delay)
    s = 2j * math.pi * f
    fixed = dict(fixed or {})
    free = [k for k in COEFFICIENTS if k not in fixed]
    values = dataclasses.asdict(model)
    out = []
    bad = [k for k in COEFFICIENTS if not values[k] > 0]
    if bad:
        out.append(f"non-physical fit: {', '.join(f'{k} = {values[k]:.3g}' for k in bad)} (a servo and a contact "
                   "give positive b1, b0, a1, a0)")
    nominal = thesis_nominal_plant() if bad else model
    f_poles = math.sqrt(max(nominal.a0, 1e-12)) / (2 * math.pi)
    f_zero = nominal.b0 / (2 * math.pi * nominal.b1) if nominal.b1 > 0 else float("nan")
    # relative sensitivities d(P/H)/d(log k) at the solution, and the residual's spread
    r = model(s) / H - 1.0
    J = []
    for k in free:
        step = dict(values)
        step[k] = values[k] * (1 + 1e-6) if values[k] != 0 else 1e-6
        J.append((TwoPoleOneZero(**step)(s) / H - 1.0 - r) / 1e-6)
    J = np.column_stack(J) if J else np.zeros((len(f), 0))
    A = np.vstack([J.real, J.imag])
    dof = max(A.shape[0] - A.shape[1], 1)
    sigma2 = max(float(np.sum(np.abs(r) ** 2)) / dof, 1e-6 ** 2)   # at least 1e-6 relative noise
    with np.errstate(all="ignore"):
        cov = sigma2 * np.linalg.pinv(A.T @ A)
    rel_std = np.sqrt(np.clip(np.diag(cov), 0, None))
    loose = [f"{k} +-{100 * v:.0f} %" for k, v in zip(free, rel_std) if not v <= max_relative_std]
    if loose:
        out.append(f"ill-conditioned fit: {', '.join(loose)} (1 sigma); the data span {f.min():.3g}-{f.max():.3g} Hz "
                   f"and the model's poles lie near {f_poles:.2g} Hz, its zero near {f_zero:.2g} Hz: add frequencies "
                   f"around {0.5 * f_poles:.2g}-{2 * max(f_poles, f_zero if math.isfinite(f_zero) else 0):.2g} Hz, "
                   "or fit the thesis's two-parameter family (--thesis-family)")
    with np.errstate(all="ignore"):
        corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    pairs = [(free[i], free[j], corr[i, j]) for i in range(len(free)) for j in range(i + 1, len(free))
             if abs(corr[i, j]) > max_correlation]
    if pairs and not loose:
        out.append(f"coefficients that trade against each other: {', '.join(f'{a} and {b} ({c:+.3f})' for a, b, c in pairs)}; "
                   f"the data ({f.min():.3g}-{f.max():.3g} Hz) pin a combination, not each: fit the thesis's "
                   "two-parameter family (--thesis-family), or add frequencies around the poles")
    if not fixed:   # outside the band, but one of the coefficients the data do not pin
        pn = thesis_nominal_plant()
        unpinned = {k for k, v in zip(free, rel_std) if not v <= max_relative_std} | {k for p in pairs for k in p[:2]}
        off = [k for k, b in inside_thesis_band(model).items() if not b["inside"] and k in unpinned]
        near = float(np.max(np.abs(H / pn(s) - 1.0)))
        if off and near < near_nominal:
            out.append(f"{', '.join(off)} outside the band of (4.23) while the data are within {100 * near:.1f} % of Pn "
                       "at every frequency: the distance is the free fit's, not the plant's; fit the thesis's "
                       "two-parameter family (--thesis-family) to place the plant in the band")
    return out
