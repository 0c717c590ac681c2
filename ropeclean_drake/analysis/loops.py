"""The thesis's transfer functions and stability tests (Sec. 4.1.2, 4.2.1.2-4.2.1.5).

All in SI (N, m, s) unless a name says otherwise; python-control objects.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math

import control
import numpy as np

from .. import thesis

if TYPE_CHECKING:   # gains are duck-typed: anything with M, B, k0, kp, kd, ki, eta
    from ..control.gains import ImpedanceGains

Q_COEFFICIENTS = {
    # 1 + a1 x + a2 x^2 + a3 x^3 + a4 x^4 with x = tau s (Eq. 4.25)
    "butterworth": (2.613125929752753, 3.414213562373095, 2.613125929752753, 1.0),
    "binomial": (4.0, 6.0, 4.0, 1.0),
}


def nominal_plant() -> control.TransferFunction:
    """Pn(s) of Eq. (4.23), command position (m) -> force (N)."""
    return control.tf([thesis.PN_B1 * 1000, thesis.PN_B0 * 1000], [1.0, thesis.PN_A1, thesis.PN_A0])


def q_filter(fc: float, kind: str = "butterworth") -> control.TransferFunction:
    """Q(s) = (1 + a1 tau s) / (1 + a1 tau s + a2 (tau s)^2 + a3 (tau s)^3 + a4 (tau s)^4), Eq. (4.25).

    Order 4, relative degree 3; tau = 1 / (2 pi fc)."""
    if not (isinstance(fc, (int, float)) and math.isfinite(fc) and fc > 0):
        raise ValueError(f"Q-filter cut-off must be a positive frequency in Hz, got {fc!r}")
    if kind not in Q_COEFFICIENTS:
        raise ValueError(f"Q-filter kind must be one of {sorted(Q_COEFFICIENTS)}, got {kind!r}")
    a1, a2, a3, a4 = Q_COEFFICIENTS[kind]
    tau = 1.0 / (2 * math.pi * fc)
    return control.tf([a1 * tau, 1.0], [a4 * tau ** 4, a3 * tau ** 3, a2 * tau ** 2, a1 * tau, 1.0])


def uncertainty_weight() -> control.TransferFunction:
    """W2(s) of Eq. (4.27)."""
    c = thesis.W2_CORNERS
    return (control.tf([1 / c["zero_1"], 1], [1 / c["pole_1"], 1])
            * control.tf([1 / c["zero_2"], 1], [1 / c["pole_2"], 1]))


def impedance_controller(gains: ImpedanceGains) -> control.TransferFunction:
    """C(s) = -(eta + 1)(kd s^2 + (kp + 1) s + ki) / (M s^3 + B s^2 + k0 s), Eq. (4.39).

    From the force error E_f (N) to the position correction x_t (m) in the thesis's convention
    (x away from the wall)."""
    g = gains
    return control.tf([-(g.eta + 1) * g.kd, -(g.eta + 1) * (g.kp + 1), -(g.eta + 1) * g.ki],
                      [g.M, g.B, g.k0, 0.0])


def characteristic_polynomial(gains: ImpedanceGains, ke: float) -> np.ndarray:
    """Lambda(s) = M s^3 + a0 s^2 + a1 s + a2 of Eq. (4.14), coefficients highest first."""
    g = gains
    return np.array([g.M, g.B + ke * (1 + g.eta) * g.kd, g.k0 + ke * (1 + g.kp) * (1 + g.eta),
                     ke * (1 + g.eta) * g.ki])


def _routh(poly):
    p = np.trim_zeros(np.asarray(poly, dtype=float), "f")
    if p.size == 0:
        raise ValueError("empty polynomial")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"polynomial has non-finite coefficients: {p}")
    n = p.size - 1
    cols = (n + 2) // 2
    table = np.zeros((n + 1, cols))
    table[0, :len(p[0::2])] = p[0::2]
    if n >= 1:
        table[1, :len(p[1::2])] = p[1::2]
    eps = 1e-9 * max(np.abs(p).max(), 1.0)
    special = []
    for i in range(2, n + 1):
        if np.all(table[i - 1] == 0.0):
            order = n - (i - 2)
            powers = order - 2 * np.arange(cols)
            table[i - 1] = np.where(powers > 0, table[i - 2] * powers, 0.0)
            special.append(f"zero row s^{n - i + 1}: auxiliary polynomial of row s^{n - i + 2}")
        if table[i - 1, 0] == 0.0:
            table[i - 1, 0] = eps
            special.append(f"zero pivot in row s^{n - i + 1}: replaced by epsilon")
        for j in range(cols - 1):
            table[i, j] = (table[i - 1, 0] * table[i - 2, j + 1] - table[i - 2, 0] * table[i - 1, j + 1]) / table[i - 1, 0]
    return p, table, special


def routh_array(poly) -> np.ndarray:
    """The Routh array of a real polynomial (highest power first).

    Special cases: a zero first-column entry in an otherwise non-zero row is replaced by a small
    epsilon (the limit argument); a row of zeros is replaced by the derivative of the auxiliary
    polynomial formed from the row above.
    """
    return _routh(poly)[1]


def routh_hurwitz(poly) -> dict:
    """Routh-Hurwitz verdict: {'stable', 'sign_changes', 'array', 'marginal', 'special'}.

    ``sign_changes`` in the first column counts right-half-plane roots; ``marginal`` is set when a
    zero row (roots symmetric about the origin, e.g. on the imaginary axis) or a zero pivot
    occurred, or the constant term is zero (a root at 0); ``stable`` needs neither."""
    p, table, special = _routh(poly)
    signs = np.sign(table[:, 0])
    changes = int(np.sum(signs[1:] != signs[:-1]))
    marginal = bool(special) or p[-1] == 0
    return {"stable": changes == 0 and not marginal, "sign_changes": changes, "array": table,
            "marginal": marginal, "special": special}


def thesis_sufficient_condition(gains: ImpedanceGains, ke: float) -> bool:
    """Eq. (4.15): (kp + 1) kd - ki / (ke (eta + 1)) > 0, sufficient for a0 a1 - a2 > 0."""
    return (gains.kp + 1) * gains.kd - gains.ki / (ke * (gains.eta + 1)) > 0


def check_gains(gains: ImpedanceGains, ke: float) -> dict:
    """Exact Hurwitz test of Lambda(s) (Eq. 4.14) at contact stiffness ``ke`` (N/m).

    Returns the verdict with the polynomial, its roots and the thesis's sufficient condition."""
    if not (ke > 0 and math.isfinite(ke)):
        raise ValueError(f"contact stiffness must be positive and finite, got {ke}")
    poly = characteristic_polynomial(gains, ke)
    verdict = routh_hurwitz(poly)
    return {"stable": verdict["stable"], "polynomial": poly, "roots": np.roots(poly),
            "routh": verdict, "thesis_condition": thesis_sufficient_condition(gains, ke)}
