"""Position-based force-tracking impedance control with adaptive stiffness (FTIC), Sec. 4.1.

The adaptation law (4.4), K(t) = (kp E + kd Edot + ki int E) / x_dc + k0 with x_d = x_d0 +
eta x_dc, turns the target impedance (4.3) into the well-posed linear form (4.5):

    M xddot_dc + B xdot_dc + k0 x_dc = -(kp + 1) E - kd Edot - ki int E,      x_t = (eta + 1) x_dc

(4.36)-(4.39), i.e. x_t = C(s) E with C(s) = -(eta+1)(kd s^2 + (kp+1) s + ki)/(M s^3 + B s^2 + k0 s).
Here x_t is in the thesis's convention (away from the wall); the unit's pad distance moves by
dh = -x_t. Implemented for both sides as one discrete C++ LinearSystem: the realisation with
states [int E, x_dc, w = xdot_dc + kd E / M] discretised by Tustin's rule at the control period
(0.056 % from C(s) at 10 Hz for T = 1 ms with the thesis-sim gains; the thesis's backward
differences, Eq. 4.58, are 5.3 % off there; both measured in ``tests/test_control_laws.py``). K(t)
itself is only a log: ``adaptive_stiffness``.

Anti-windup (``ftic_with_anti_windup``): conditional integration. When the stroke, angle or speed
limit held the last command short of the requested one (``shortfall`` = requested - applied, per
side) and the force error pushes further the same way (C' has a positive DC gain, so E > 0 asks
for more dh), the whole FTIC state (int E, x_dc, w) is held; it integrates again as soon as the
error turns or the limit releases. ``ftic_law`` gives the symbolic update, which the controller's
C++ ``control_law`` system evaluates with the force input and the SMC.
"""

from __future__ import annotations

import numpy as np
import scipy.signal
from pydrake.symbolic import MakeVectorVariable, abs as sym_abs, if_then_else
from pydrake.systems.primitives import LinearSystem, SymbolicVectorSystem

from ..expressions import nan_unless
from ..model.gains import ImpedanceGains

def impedance_state_space(gains: ImpedanceGains):
    """Continuous (A, B, C, D) of one side: input E (N); outputs [dh (m), x_dc (m), int E (N s)]."""
    g = gains
    A = np.array([[0.0, 0.0, 0.0],
                  [0.0, 0.0, 1.0],
                  [-g.ki / g.M, -g.k0 / g.M, -g.B / g.M]])
    B = np.array([[1.0], [-g.kd / g.M], [(g.B * g.kd / g.M - (g.kp + 1)) / g.M]])
    C = np.array([[0.0, -(g.eta + 1), 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    D = np.zeros((3, 1))
    return A, B, C, D


def ftic_system(gains: ImpedanceGains, period: float) -> LinearSystem:
    """Both sides' FTIC, discretised (Tustin) at ``period``.

    Input E_f (2, N). Output [dh (2, m, toward the wall), x_dc (2, m), int E (2, N s)].
    """
    A, B, C, D = impedance_state_space(gains)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), period, method="bilinear")
    n, m = Ad.shape[0], 1
    A2 = np.kron(np.eye(2), Ad)
    B2 = np.kron(np.eye(2), Bd)
    # Reorder outputs so that each quantity is a 2-vector [side 1, side 2].
    rows = [(q, side) for q in range(3) for side in range(2)]
    C2 = np.zeros((6, 2 * n)); D2 = np.zeros((6, 2 * m))
    for r, (q, side) in enumerate(rows):
        C2[r, side * n:(side + 1) * n] = Cd[q]
        D2[r, side * m:(side + 1) * m] = Dd[q]
    return LinearSystem(A2, B2, C2, D2, period)


def windup_gate(error, shortfall):
    """1 where the state may integrate, 0 where a limit holds against the error (symbolic)."""
    return if_then_else(error * shortfall > 0, 0.0, 1.0)


FTIC_ROWS = {"dh": slice(0, 2), "x_dc": slice(2, 4), "int_error": slice(4, 6)}


def ftic_law(x, error, shortfall, gains: ImpedanceGains, period: float):
    """Symbolic FTIC with conditional integration: (next state, output) for state ``x`` (6), force
    error ``error`` (2) and ``shortfall`` (2), expressions or variables. The output rows are those
    of ``FTIC_ROWS``; the update is ``ftic_system``'s, held per side while a limit holds against the
    error (``windup_gate``)."""
    linear = ftic_system(gains, period)
    Ad, Bd, Cd, Dd = linear.A(), linear.B(), linear.C(), linear.D()
    n = Ad.shape[0] // 2
    e = np.asarray(error)
    step = Ad.dot(x) + Bd.dot(e) - x
    gate = [windup_gate(e[side], shortfall[side]) for side in range(2)]
    update = np.array([x[i] + gate[i // n] * step[i] for i in range(2 * n)])
    return update, Cd.dot(x) + Dd.dot(e)


def ftic_with_anti_windup(gains: ImpedanceGains, period: float) -> SymbolicVectorSystem:
    """``ftic_law`` as a system: input [E_f (2, N), shortfall (2, m)], the output rows of
    ``FTIC_ROWS``. Equal to ``ftic_system`` while no limit holds (shortfall 0)."""
    x = MakeVectorVariable(6, "x")
    e = MakeVectorVariable(2, "E")
    short = MakeVectorVariable(2, "shortfall")
    update, output = ftic_law(x, e, short, gains, period)
    return SymbolicVectorSystem(state=x, input=np.concatenate([e, short]), dynamics=update,
                                output=output, time_period=period)


def adaptive_stiffness(gains: ImpedanceGains, error, error_rate, int_error, x_dc):
    """K(t) of Eq. (4.4); NaN where |x_dc| is too small for the ratio to mean anything."""
    g = gains
    x_dc = np.asarray(x_dc, float)
    num = g.kp * np.asarray(error) + g.kd * np.asarray(error_rate) + g.ki * np.asarray(int_error)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = num / x_dc + g.k0
    return np.where(np.abs(x_dc) > 1e-9, k, np.nan)


def adaptive_stiffness_system(gains: ImpedanceGains) -> SymbolicVectorSystem:
    """K(t) (2, N/m) of Eq. (4.4) for logging, computed on demand from [E, Edot, int E, x_dc] (8):
    a stateless C++ system, NaN where |x_dc| <= 1e-9 (as ``adaptive_stiffness``)."""
    v = MakeVectorVariable(8, "v")
    g = gains
    out = []
    for side in range(2):
        e, rate, integral, x_dc = v[side], v[2 + side], v[4 + side], v[6 + side]
        safe = if_then_else(sym_abs(x_dc) > 1e-9, x_dc, 1.0)
        out.append(nan_unless(sym_abs(x_dc) > 1e-9, (g.kp * e + g.kd * rate + g.ki * integral) / safe + g.k0))
    return SymbolicVectorSystem(input=v, output=out)
