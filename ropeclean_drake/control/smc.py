"""Discrete sliding-mode controller (SMC), Sec. 4.2.2, Eq. (4.57)-(4.64), as corrected here.

Derivation. Backward differences (4.58)-(4.59) turn the impedance law (4.57) into (4.60):

    Mbar x_{k-2} + Bbar x_{k-1} + Kbar x_k = -E_k - b1 E_{k-1} - b2 E_k - b3 S_{k-2},

(x = x_dc, S_k = E_k + ... + E_1; Mbar = M/T^2, Bbar = -2M/T^2 - B/T, Kbar = M/T^2 + B/T + k0,
b1 = -kd/T + ki T, b2 = kp + kd/T + ki T, b3 = ki T). The sliding function is
s_k = c E_k + K2 S_{k-1}. The equivalent control is the x_k for which Delta s_k = 0, i.e. for which
the impedance model predicts E_k = (1 - K2/c) E_{k-1}: the lone -E_k of (4.60) is replaced by that
prediction, which is what (4.61) does when solved consistently:

    Kbar x_k = -Mbar x_{k-2} - Bbar x_{k-1} - b1 E_{k-1} - b2 E_k - b3 S_{k-2} + (K2/c - 1) E_{k-1}.

The printed (4.62) has (K2 - 1)/c S_{k-1} in the last term: S_{k-1} (the sum) where s_{k-1} (the
sliding value) belongs, since (K2 S_{k-1} - s_{k-1})/c = (K2/c - 1) E_{k-1}. Taken literally (4.62)
adds integral action of DC gain (eta + 1)/k0 per N s, and the loop with Pn has a gain margin of 0.08.

So the corrected equivalent control is FTIC with its unit term delayed one step and scaled by
(1 - K2/c). This system adds exactly the difference to FTIC's output, computed in the thesis's own
discretisation: y with Kbar y_k + Bbar y_{k-1} + Mbar y_{k-2} = E_k + (K2/c - 1) E_{k-1},
dh_eq = -(eta + 1) y_k. Its size is (eta + 1) lambda T / k0 per N s at DC and ~(eta+1) T/(M w) at
high frequency: with the thesis's gains, below 1e-3 of FTIC's at every frequency (tested), so the
equivalent control *is* FTIC. What the SMC adds is the switching term u_sw = Ks sign(s_{k-1})
(4.63), here with a boundary layer: Ks sat(s_{k-1} / phi).

Inside the layer (|s| <= phi) the switching term is linear: a PI on the force error,
(Ks c / phi) (E + lambda int E) with K2 = c lambda T. With the defaults the sliding value is inside
the layer most of the time, so the SMC acts as that PI (what raises the loop's crossover and
phase margin), and it saturates at Ks where the error is large. The constants follow a rule
(``SmcConfig``); ``reaching_report`` measures what (4.64) presumes.

Sign: the thesis derives s_k = s_{k-1} - c Kbar (Ks sign(s_{k-1}) + d~) from the impedance
equation, in its coordinate x (away from the wall). On the plant moving away from the wall
*raises* E_f, so the switching must move toward the wall when s > 0: dh_sw = +Ks sat(s/phi).

Two kinds (``SmcConfig.kind``). ``project``, this project's design: the boundary layer above, its
constants set by the rule of ``SmcConfig``. ``thesis``, the law as (4.61)-(4.63) write it with the
s/S slip corrected: the pure sign law u_sw = Ks sign(s_{k-1}), with c, K2 and Ks as given (the
thesis states none of them; ``k2`` None takes K2 = c lam T), no boundary layer.

Anti-windup: the sum S and the equivalent-control recursion are held, like FTIC's state, while a
limit holds against the error (``impedance.windup_gate``). One C++ ``SymbolicVectorSystem``.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, Optional

import numpy as np
from pydrake.symbolic import MakeVectorVariable, if_then_else
from pydrake.systems.primitives import SymbolicVectorSystem

from ..config import ConfigError
from ..expressions import clamp
from .dob import dob_error_stats
from ..model.gains import ImpedanceGains
from .impedance import windup_gate


@dataclasses.dataclass
class SmcConfig:
    """c (-), lambda (1/s: K2 = c lambda T), switching gain Ks (m), boundary layer phi (N).

    The rule (docs/controllers.md, "The SMC"), checked by ``tests/test_control_laws.py``:
    - the layer's slope Ks c / phi = 1.5 mm/N is the PI gain at which the loop with Pn, FTIC and
      the 4.5 ms sampling delay keeps ||W2 T||_inf <= 0.75 against the thesis's uncertainty weight
      (4.27) (0.73 with thesis-sim; 25 % to spare for the plant's stroke-end variation);
    - Ks = 13 mm covers the p99 of the DOB's estimation error |d - d_hat| that the simulated
      stations measure on the thesis's hardest sine (0.4 Hz, 30 mm; 12.6 mm with the 1.3 Hz Q), so
      that the premise Ks >= |d~| of (4.64) holds;
    - phi = Ks c / slope = 8.7 N follows; it is 170 times the load-cell noise (0.05 N), so noise
      cannot chatter the switch.
    Inside the layer, which is almost always, the SMC is the PI 1.5 mm/N (E + lam int E).

    ``kind: thesis`` is the thesis's law instead (module docstring): the sign law, no layer
    (``boundary_layer`` is not used), and K2 = ``k2`` when given (else c lam T).
    """

    kind: Literal["project", "thesis"] = "project"
    c: float = 1.0
    lam: float = 1.0
    switching_gain: float = 13e-3
    boundary_layer: float = 13e-3 / 1.5e-3
    k2: Optional[float] = None

    def __post_init__(self):
        if self.kind not in ("project", "thesis"):
            raise ConfigError(f"smc.kind must be 'project' (this project's boundary layer) or 'thesis' "
                              f"(the sign law of Eq. 4.63), got {self.kind!r}")
        if not (self.c > 0 and self.lam >= 0 and self.switching_gain >= 0 and self.boundary_layer >= 0):
            raise ConfigError(f"smc: need c > 0, lam >= 0, switching_gain >= 0, boundary_layer >= 0: {self}")
        if self.k2 is not None and not (self.k2 >= 0 and self.kind == "thesis"):
            raise ConfigError(f"smc.k2 (K2 of Eq. 4.61) is set only with kind: thesis, and >= 0: {self}")

    @property
    def layer(self) -> float:
        """The boundary layer phi in force (N): 0 for the thesis's sign law."""
        return 0.0 if self.kind == "thesis" else self.boundary_layer

    @property
    def layer_slope(self) -> float:
        """Ks c / phi (m/N): the proportional gain of the switching term inside the layer."""
        return self.switching_gain * self.c / self.layer if self.layer > 0 else float("inf")

    def sliding_k2(self, period: float) -> float:
        """K2 of s = c E + K2 S (Eq. 4.61) at the control ``period`` (s)."""
        return self.k2 if self.k2 is not None else self.c * self.lam * period


def equivalent_control_coefficients(gains: ImpedanceGains, config: SmcConfig, period: float) -> dict:
    """Mbar, Bbar, Kbar of (4.60) and the corrected (4.62)'s extra coefficient K2/c - 1."""
    T = period
    return {"Mbar": gains.M / T ** 2, "Bbar": -2 * gains.M / T ** 2 - gains.B / T,
            "Kbar": gains.M / T ** 2 + gains.B / T + gains.k0, "K2": config.sliding_k2(T),
            "unit_delayed": config.sliding_k2(T) / config.c - 1.0}


SMC_OUTPUTS = {"position": slice(0, 2), "sliding": slice(2, 4)}
SMC_STATE = ("S", "s", "y1", "y2", "e1")   # per side, side 1 first (``sliding_mode_law``)


def sliding_mode_law(x, error, shortfall, config: SmcConfig, gains: ImpedanceGains, period: float):
    """Symbolic SMC: (next state, output [dh (2, m), s (2, N)]) for state ``x`` (10), force error
    ``error`` (2) and ``shortfall`` (2), expressions or variables.

    State per side: S (sum of E), s (last sliding value), y_{k-1}, y_{k-2}, E_{k-1} (the
    equivalent-control recursion). dh = -(eta + 1) y_k + Ks sat(s_{k-1} / phi)."""
    k = equivalent_control_coefficients(gains, config, period)
    dynamics, position, sliding = [], [], []
    for side in range(2):
        S, s, y1, y2, e1 = x[len(SMC_STATE) * side:len(SMC_STATE) * (side + 1)]
        E = error[side]
        gate = windup_gate(E, shortfall[side])
        y = (-k["Mbar"] * y2 - k["Bbar"] * y1 + E + k["unit_delayed"] * e1) / k["Kbar"]
        dynamics += [S + gate * E, config.c * E + k["K2"] * S,
                     y1 + gate * (y - y1), y2 + gate * (y1 - y2), e1 + gate * (E - e1)]
        if config.layer > 0:
            switch = clamp(s / config.layer, -1.0, 1.0)
        else:
            switch = if_then_else(s > 0, 1.0, if_then_else(s < 0, -1.0, 0.0))
        position.append(-(gains.eta + 1) * y + config.switching_gain * switch)
        sliding.append(s)
    return np.array(dynamics), np.array(position + sliding)


def sliding_mode_system(config: SmcConfig, gains: ImpedanceGains, period: float) -> SymbolicVectorSystem:
    """``sliding_mode_law`` as a system: input [E_f (2, N), shortfall (2, m)], output [dh (2, m), s (2, N)]."""
    x = MakeVectorVariable(10, "smc")
    e = MakeVectorVariable(2, "E")
    short = MakeVectorVariable(2, "shortfall")
    dynamics, output = sliding_mode_law(x, e, short, config, gains, period)
    return SymbolicVectorSystem(state=x, input=np.concatenate([e, short]), dynamics=dynamics,
                                output=output, time_period=period)


def reaching_report(sliding, config: SmcConfig, dob_error=None) -> dict:
    """What (4.64) presumes and what the SMC did, from a run's logs at the control period.

    ``sliding`` (N, 2): s_k; ``dob_error`` (N, 2): d - d_hat (m) against the true lumped disturbance
    (``dob.lumped_disturbance``), NaN where unknown. Returns the share of samples inside the
    boundary layer (where the SMC is the linear PI), the share of steps outside it in which |s|
    shrank, and, with ``dob_error``, its p95 and maximum and the share of samples where the premise
    Ks >= |d - d_hat| holds. (4.64) itself only shows that s moves toward zero, not that |s| shrinks:
    with Kbar ~ 1e9 N/m the impedance model's step would overshoot by orders of magnitude.
    """
    s = np.asarray(sliding, float)
    inside = np.abs(s) <= config.layer
    prev, new = np.abs(s[:-1]), np.abs(s[1:])
    outside = ~inside[:-1]
    out = {"inside_layer": float(inside.mean()),
           "shrank_outside_layer": float((new[outside] < prev[outside]).mean()) if outside.any() else float("nan")}
    if dob_error is not None:
        out.update(dob_error_stats(dob_error, config.switching_gain))
    return out
