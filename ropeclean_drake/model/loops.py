"""The thesis's transfer functions and stability tests (Sec. 4.1.2, 4.2.1.2-4.2.1.5).

All in SI (N, m, s) unless a name says otherwise; python-control objects.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import control
import numpy as np
from scipy.optimize import minimize_scalar

from . import polynomials, thesis
from .contact import ContactConfig
from .dob import DobConfig, q_filter
from .units import per_mm_to_per_m

if TYPE_CHECKING:   # gains are duck-typed: anything with M, B, k0, kp, kd, ki, eta
    from .gains import ImpedanceGains

def validate_transfer_function(tf, name: str = "transfer function", strictly_proper: bool = False):
    """Raise ``ValueError`` for an empty, non-SISO, non-finite or non-proper transfer function."""
    if not isinstance(tf, control.TransferFunction):
        try:
            tf = control.tf(tf)
        except Exception as err:  # noqa: BLE001 - python-control raises several types
            raise ValueError(f"{name}: not a transfer function ({err})") from err
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise ValueError(f"{name}: expected a SISO transfer function, got {tf.noutputs}x{tf.ninputs}")
    num = np.trim_zeros(np.atleast_1d(np.asarray(tf.num[0][0], float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(tf.den[0][0], float)), "f")
    if den.size == 0 or not np.any(den):
        raise ValueError(f"{name}: empty or zero denominator")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError(f"{name}: non-finite coefficients")
    if num.size > den.size or (strictly_proper and num.size == den.size and np.any(num)):
        raise ValueError(f"{name}: not {'strictly ' if strictly_proper else ''}proper "
                         f"(numerator degree {num.size - 1} > denominator degree {den.size - 1})"
                         if num.size > den.size else f"{name}: not strictly proper")
    return tf


def pn_coefficients(a0_scale: float = 1.0, b1_scale: float = 1.0, ke_scale: float = 1.0) -> tuple:
    """(b1, b0, a1, a0) of Pn(s) = (b1 s + b0) / (s^2 + a1 s + a0), Eq. (4.23), in SI (N/m), with a0
    and b1 scaled inside the band (+-2 %, +-100 %; b1 = be a0 scales with the contact's damping) and
    b0 = ke a0 by ``ke_scale`` (the contact stiffness of a wall or brush the identification did not
    see). The one source of Pn's numbers: the plants of the analysis, the linear station
    (``physics.drive.side_plants``) and the identification's reference (``analysis.sysid``)."""
    return (per_mm_to_per_m(thesis.PN_B1) * b1_scale, per_mm_to_per_m(thesis.PN_B0) * ke_scale,
            thesis.PN_A1, thesis.PN_A0 * a0_scale)


def plant_in_band(a0_scale: float = 1.0, b1_scale: float = 1.0, ke_scale: float = 1.0) -> control.TransferFunction:
    """Pn of Eq. (4.23) moved inside its band (``pn_coefficients``), command position (m) -> force (N)."""
    b1, b0, a1, a0 = pn_coefficients(a0_scale, b1_scale, ke_scale)
    return control.tf([b1, b0], [1.0, a1, a0])


def contact_plant(contact: ContactConfig, a0_scale: float = 1.0) -> control.TransferFunction:
    """The plant of a contact other than the identified one (``plant_in_band`` at its scales)."""
    ke_scale, be_scale = contact.scales()
    return plant_in_band(a0_scale, be_scale, ke_scale)


def nominal_plant() -> control.TransferFunction:
    """Pn(s) of Eq. (4.23), command position (m) -> force (N)."""
    return plant_in_band()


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


def thesis_condition_value(gains: ImpedanceGains, ke: float) -> float:
    """Left side of Eq. (4.15) with M kept: (kp + 1) kd - M ki / (ke (eta + 1)) (s).

    The Routh row s^1 of Lambda(s) = M s^3 + a0 s^2 + a1 s + a2 is (a0 a1 - M a2) / a0; the thesis
    sets M = 1 (N s^2/mm) and drops it. Bounding a0 a1 below by its ke^2 term gives
    a0 a1 - M a2 > ke^2 (eta + 1)^2 [(kp + 1) kd - M ki / (ke (eta + 1))], so a positive value is
    sufficient (not necessary) for the Routh condition. Units: M / ke in s^2, so SI and the
    thesis's N/mm give the same number."""
    return (gains.kp + 1) * gains.kd - gains.M * gains.ki / (ke * (gains.eta + 1))


def thesis_sufficient_condition(gains: ImpedanceGains, ke: float) -> bool:
    """Eq. (4.15), with M: (kp + 1) kd - M ki / (ke (eta + 1)) > 0, sufficient for a0 a1 > M a2."""
    return thesis_condition_value(gains, ke) > 0


def check_gains(gains: ImpedanceGains, ke: float) -> dict:
    """Exact Hurwitz test of Lambda(s) (Eq. 4.14) at contact stiffness ``ke`` (N/m).

    Returns the verdict with the polynomial, its roots and the thesis's sufficient condition
    (4.15) with M (``thesis_condition``: holds or not; ``thesis_condition_value``). Lambda(s)
    assumes ideal position control: ``check_loop`` closes the loop around the plant Pn too."""
    if not (ke > 0 and math.isfinite(ke)):
        raise ValueError(f"contact stiffness must be positive and finite, got {ke}")
    poly = characteristic_polynomial(gains, ke)
    verdict = routh_hurwitz(poly)
    return {"stable": verdict["stable"], "polynomial": poly, "roots": np.roots(poly),
            "routh": verdict, "thesis_condition": thesis_sufficient_condition(gains, ke),
            "thesis_condition_value": thesis_condition_value(gains, ke)}


def check_loop(gains: ImpedanceGains, plant=None) -> dict:
    """Routh-Hurwitz test of the FTIC loop closed around the plant (Pn unless given): the roots of
    1 + Pn C'(s), with the margins of L = Pn C' and the damping of the least-damped pole.

    Keys: ``stable``, ``poles``, ``routh``, ``zeta`` (min over the complex poles; 1 if none),
    and the ``margins`` dict."""
    L = open_loop(gains, plant)
    poly = np.polyadd(L.den[0][0], L.num[0][0])
    verdict = routh_hurwitz(poly)
    poles = np.roots(poly)
    complex_poles = poles[np.abs(poles.imag) > 1e-9]
    zeta = float(np.min(-complex_poles.real / np.abs(complex_poles))) if complex_poles.size else 1.0
    return {"stable": verdict["stable"], "poles": poles, "routh": verdict, "zeta": zeta,
            "margins": margins(gains, plant)}


# --- Loops with the identified plant (Sec. 4.2.1.4-4.2.1.5) -------------------------------------
#
# Sign convention: C(s) of Eq. (4.39) gives x_t in the thesis's coordinate (away from the wall);
# the plant Pn takes a position toward the wall. The physically consistent loop therefore uses
# C'(s) = -C(s) (position correction toward the wall per N of force error), L = Pn C'. The
# thesis's (4.43)-(4.46) write Pn C with C of its own sign; with the printed negative C that
# would be positive feedback, so every formula below uses C'.


def open_loop(gains: "ImpedanceGains", plant=None) -> control.TransferFunction:
    """L(s) = Pn(s) C'(s): force error -> force, through FTIC and the plant."""
    plant = nominal_plant() if plant is None else validate_transfer_function(plant, "plant")
    return plant * (-impedance_controller(gains))


def error_from_wall(gains: "ImpedanceGains", ke: float) -> control.TransferFunction:
    """E_f / X_e of Eq. (4.14) under ideal position control: -ke s (M s^2 + B s + k0) / Lambda(s)."""
    g = gains
    return control.tf(-ke * np.array([g.M, g.B, g.k0, 0.0]), characteristic_polynomial(gains, ke))


def error_from_reference(gains: "ImpedanceGains", ke: float) -> control.TransferFunction:
    """E_f / F_ref of Eq. (4.14): s (M s^2 + B s + k0) / Lambda(s)."""
    g = gains
    return control.tf([g.M, g.B, g.k0, 0.0], characteristic_polynomial(gains, ke))


def final_values(gains: "ImpedanceGains", ke: float) -> dict:
    """Final-value theorem of Eq. (4.16): lim_{t->inf} E_f for unit steps of wall and reference.

    For a unit step input 1/s, lim s E(s) = G(0); both are 0 because the numerators carry s."""
    return {"wall_step": float(np.real(control.dcgain(error_from_wall(gains, ke)))),
            "reference_step": float(np.real(control.dcgain(error_from_reference(gains, ke))))}


def dob_design(dob) -> DobConfig | None:
    """``dob`` checked: a ``DobConfig`` (the DOB's cut-off and kind), or None for no DOB (FTIC)."""
    if dob is None or isinstance(dob, DobConfig):
        return dob
    raise TypeError(f"a DOB is described by a DobConfig (cutoff_hz, kind), or None for none; got {dob!r}")


def dob_q_filter(dob: DobConfig) -> control.TransferFunction:
    """``q_filter`` of the DOB ``dob``."""
    return q_filter(dob_design(dob).cutoff_hz, dob.kind)


def complementary_with_dob(gains: "ImpedanceGains", dob: DobConfig) -> control.TransferFunction:
    """T'(s) = -(Pn C' + Q)/(Pn C' + 1), Eq. (4.45): what the uncertainty sees around the whole loop."""
    L = open_loop(gains)
    Q = dob_q_filter(dob)
    return control.minreal(-(L + Q) / (L + 1), verbose=False)


def dob_inner_loop(Q, P, Pn):
    """1 - Q + Q P/Pn: what a DOB designed on Pn (Fig. 4.20) divides the plant P by, so that the
    FTIC sees P_eff = P / (1 - Q + Q P/Pn) (= P when P = Pn) and the disturbance reaches the force
    through (1 - Q) / (1 - Q + Q P/Pn). Transfer functions or their values at the same points."""
    return 1 - Q + Q * P / Pn


def effective_plant(P, dob: DobConfig) -> control.TransferFunction:
    """P_eff = P / ``dob_inner_loop``: the plant the FTIC sees through the DOB ``dob``."""
    return control.minreal(P / dob_inner_loop(dob_q_filter(dob), P, nominal_plant()), verbose=False)


def closed_loop_from_reference(gains: "ImpedanceGains", dob: DobConfig | None = None,
                               plant=None) -> control.TransferFunction:
    """F / F_ref with FTIC (and the DOB ``dob`` when given), P = Pn unless ``plant``.

    With the DOB, u_t = u - Q (P_n^-1 F - u_t) and F = P u_t: the loop from u to F is
    P / (1 - Q + Q P Pn^-1), which is P when P = Pn."""
    P = nominal_plant() if plant is None else validate_transfer_function(plant, "plant")
    Cp = -impedance_controller(gains)
    if dob_design(dob) is not None:
        P = effective_plant(P, dob)
    L = P * Cp
    return control.minreal(L / (1 + L), verbose=False)


def hinf_norm(tf: control.TransferFunction, w_min: float = 0.0, w_max: float = 1e4, n: int = 4000):
    """(peak |G(jw)|, w at the peak) over [w_min, w_max] rad/s: a log grid refined by a bounded
    scalar search; w_min = 0 takes in DC itself (the whole axis up to w_max)."""
    tf = validate_transfer_function(tf)
    if w_min <= 0:
        dc = abs(complex(tf(0.0)))
        peak, w_peak = hinf_norm(tf, 1e-6, w_max, n)
        return (dc, 0.0) if dc >= peak else (peak, w_peak)
    w = np.logspace(np.log10(w_min), np.log10(w_max), n)
    mag = np.abs(tf(1j * w))
    i = int(np.argmax(mag))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, n - 1)]
    res = minimize_scalar(lambda x: -abs(tf(1j * x)), bounds=(lo, hi), method="bounded")
    if -res.fun > mag[i]:
        return float(-res.fun), float(res.x)
    return float(mag[i]), float(w[i])


def robust_stability(fc_values, gains: "ImpedanceGains" | None = None, kind: str = "butterworth",
                     away_from_dc: float = 0.1) -> list[dict]:
    """Small-gain tests of Eq. (4.35) and (4.46) against the Q-filter cut-off.

    For each fc (Hz): ||W2 Q||_inf (DOB alone) and ||W2 T'||_inf (whole loop, needs ``gains``),
    each over the whole axis and over w >= ``away_from_dc`` rad/s. With the printed W2 and Q,
    W2(0) Q(0) = 1 exactly, so the whole-axis norm can never be < 1 strictly; the thesis's
    1-2 Hz vs >= 3 Hz verdict is about the peak away from DC.
    """
    W2 = uncertainty_weight()
    rows = []
    for fc in fc_values:
        Q = q_filter(fc, kind)
        row = {"fc_hz": float(fc), "kind": kind}
        wt = (("WT", W2 * complementary_with_dob(gains, DobConfig(cutoff_hz=float(fc), kind=kind))),) if gains else ()
        for label, tf in (("WQ", W2 * Q),) + wt:
            whole, w_whole = hinf_norm(tf)
            away, w_away = hinf_norm(tf, w_min=away_from_dc)
            row[f"{label}_whole"] = whole
            row[f"{label}_away"] = away
            row[f"{label}_peak_rad_s"] = w_away
            row[f"{label}_stable"] = away < 1.0
        rows.append(row)
    return rows


def robustness_at(gains: "ImpedanceGains", dob: DobConfig) -> dict:
    """``robust_stability``'s row at the DOB's own cut-off: (4.35) and (4.46) for this design."""
    return robust_stability([dob_design(dob).cutoff_hz], gains, dob.kind)[0]


def admitting_tests(gains: "ImpedanceGains", dob: DobConfig) -> str:
    """Which small-gain test certifies the DOB ``dob`` with ``gains`` (away from DC, ``robustness_at``):
    ``both``, ``(4.35)`` (the DOB alone, ||W2 Q||_inf < 1: the thesis's own test), ``(4.46)`` (the
    whole loop, ||W2 T'||_inf < 1: the default cut-off's) or ``neither``."""
    row = robustness_at(gains, dob)
    return {(True, True): "both", (True, False): "(4.35)", (False, True): "(4.46)",
            (False, False): "neither"}[(bool(row["WQ_stable"]), bool(row["WT_stable"]))]


def largest_stable_cutoff(gains=None, kind: str = "butterworth", lo: float = 0.05, hi: float = 20.0,
                          key: str = "WQ", away_from_dc: float = 0.1, tol: float = 1e-3) -> float:
    """Largest fc (Hz) with the away-from-DC norm of ``key`` ('WQ' or 'WT') below 1, by bisection."""
    def ok(fc):
        return robust_stability([fc], gains, kind, away_from_dc)[0][f"{key}_stable"]
    if not ok(lo):
        return float("nan")
    if ok(hi):
        return float("inf")
    while hi - lo > tol * lo:
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return float(lo)


def margins(gains: "ImpedanceGains", plant=None) -> dict:
    """Gain margin (abs) and phase margin (deg) of L = Pn C', each with the frequency where it is read.

    The gain margin is read at the phase crossover (angle L = -180 deg), ``w_phase_crossover``;
    the phase margin at the gain crossover (|L| = 1), ``w_gain_crossover`` (rad/s). python-control's
    ``margin`` returns them in the order (gm, pm, w at gm, w at pm)."""
    try:
        with np.errstate(all="ignore"):
            gm, pm, w_gm, w_pm = control.margin(open_loop(gains, plant))
    except (IndexError, ValueError, ZeroDivisionError, np.linalg.LinAlgError):
        # degenerate loops (no crossover found, coefficients under- or overflowing): no margins
        gm = pm = w_gm = w_pm = float("nan")
    return {"gain_margin": float(gm), "phase_margin_deg": float(pm), "w_phase_crossover": float(w_gm),
            "w_gain_crossover": float(w_pm)}


def closed_loop_poles(gains: "ImpedanceGains", plant=None) -> np.ndarray:
    """Poles of the FTIC loop with the plant: roots of den(C') den(P) + num(C') num(P)."""
    L = open_loop(gains, plant)
    num, den = L.num[0][0], L.den[0][0]
    return np.roots(np.polyadd(den, num))


def plant_rows(a0_scale=1.0, b1_scale=1.0, ke_scale=1.0) -> tuple:
    """(numerators (N, 2), denominators (N, 3)) of ``plant_in_band`` at the scales (arrays of N
    draws, or floats: N = 1), as rows for ``model.polynomials``."""
    b1, b0, a1, a0 = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float))
                                           for v in pn_coefficients(a0_scale, b1_scale, ke_scale)))
    return np.stack([b1, b0], axis=-1), np.stack([np.ones_like(a1), a1, a0], axis=-1)


def open_loop_rows(gains: "ImpedanceGains", Np, Dp, dob: DobConfig | None = None) -> tuple:
    """(numerators, denominators) of L = P_eff C' per plant P = Np/Dp (rows of ``plant_rows``), P_eff
    as ``effective_plant`` but uncancelled: Np Dq Nn / [(Dq - Nq) Dp Nn + Nq Np Dn] (P without DOB)."""
    mul = polynomials.multiply
    Cp = -impedance_controller(gains)
    Nc, Dc = Cp.num[0][0], Cp.den[0][0]
    if dob_design(dob) is None:
        return mul(Nc, Np), mul(Dc, Dp)
    Pn, Q = nominal_plant(), dob_q_filter(dob)
    Nn, Dn = Pn.num[0][0], Pn.den[0][0]
    Nq, Dq = Q.num[0][0], Q.den[0][0]
    inner = polynomials.add(mul(mul(polynomials.subtract(Dq, Nq), Dp), Nn), mul(mul(Nq, Np), Dn))
    return mul(mul(Nc, Np), mul(Dq, Nn)), mul(Dc, inner)


def loop_polynomials(gains: "ImpedanceGains", Np, Dp, dob: DobConfig | None = None) -> np.ndarray:
    """Characteristic polynomials (rows) of the FTIC loop around the plants P = Np/Dp, with the DOB
    when given (delay-free): den + num of ``open_loop_rows`` (Pn's zero is stable: no cancellation)."""
    num, den = open_loop_rows(gains, Np, Dp, dob)
    return polynomials.add(den, num)


def loop_polynomial(gains: "ImpedanceGains", plant=None, dob: DobConfig | None = None) -> np.ndarray:
    """``loop_polynomials`` of one plant P (Pn unless given): coefficients, highest power first."""
    P = nominal_plant() if plant is None else validate_transfer_function(plant, "plant")
    return np.trim_zeros(loop_polynomials(gains, P.num[0][0], P.den[0][0], dob), "f")


def loop_stable(gains: "ImpedanceGains", plant=None, dob: DobConfig | None = None) -> bool:
    """Routh-Hurwitz verdict on ``loop_polynomial``: the loop with that plant (and DOB) is stable."""
    return bool(routh_hurwitz(loop_polynomial(gains, plant, dob))["stable"])
