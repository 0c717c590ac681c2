"""Discrete sliding-mode controller (SMC), Sec. 4.2.2, Eq. (4.57)-(4.64).

Sliding function s_k = c E_k + K2 S_{k-1} with S the running sum of force errors (4.59). The
equivalent control (4.62) is the discretised impedance law solved for x_dc,k plus the term
(eta + 1)(K2 - 1)/(c Kbar) S_{k-1}; its impedance part is exactly FTIC, so this system adds only
that term and the switching control u_sw = Ks sign(s_{k-1}) (4.63), with an optional boundary
layer (sign -> saturation of s / phi) against chattering. The DOB term is added by the builder.

Sign: the thesis derives s_k = s_{k-1} - c Kbar (Ks sign(s_{k-1}) + d~) from the impedance
equation, in its coordinate x (away from the wall), where increasing x *lowers* the force
error's impedance residual. On the physical plant, F = -ke (x - x_e), moving away from the wall
*raises* E_f = F_ref - F. The switching must therefore move toward the wall when s > 0; in the
unit's convention (dh toward the wall) that is dh_sw = +Ks sat(s/phi), which is what this does.
Kbar = M/T^2 + B/T + k0 (Eq. 4.60). The thesis gives no values for c, K2, Ks: see SmcConfig.
"""

from __future__ import annotations

import dataclasses
import math

from pydrake.systems.framework import LeafSystem

from ..config import ConfigError
from .gains import ImpedanceGains


@dataclasses.dataclass
class SmcConfig:
    """c (-), lambda (1/s: K2 = c lambda T), switching gain Ks (m), boundary layer phi (N)."""

    c: float = 1.0
    lam: float = 1.0
    switching_gain: float = 1.5e-3
    boundary_layer: float = 1.0

    def __post_init__(self):
        if not (self.c > 0 and self.lam >= 0 and self.switching_gain >= 0 and self.boundary_layer >= 0):
            raise ConfigError(f"smc: need c > 0, lam >= 0, switching_gain >= 0, boundary_layer >= 0: {self}")


SMC_STATE = {"sum": slice(0, 2), "sliding": slice(2, 4), "position": slice(4, 6), "reaching_stats": slice(6, 8)}


class SlidingMode(LeafSystem):
    """Both sides' SMC correction dh_smc (2, m) from the force error E (2, N).

    State per side: S (sum of E), s (last sliding value), and the count of steps outside the
    boundary layer where |s_k| > |s_{k-1}| (the reaching condition 4.64 failed), for the log.
    """

    def __init__(self, config: SmcConfig, gains: ImpedanceGains, period: float):
        super().__init__()
        self._c = config.c
        self._K2 = config.c * config.lam * period
        self._Ks = config.switching_gain
        self._phi = config.boundary_layer
        kbar = gains.M / period ** 2 + gains.B / period + gains.k0
        self._g = (gains.eta + 1) * (1 - self._K2) / (config.c * kbar)
        self._error = self.DeclareVectorInputPort("force_error", 2)
        # One state vector: [S (2), s (2), dh (2), steps outside the layer, failures of (4.64)]
        self._state = self.DeclareDiscreteState(8)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("state", self._state)

    def _switch(self, s: float) -> float:
        if self._phi > 0:
            return max(-1.0, min(1.0, s / self._phi))
        return math.copysign(1.0, s) if s != 0 else 0.0

    def Update(self, context, discrete_state):
        e = self._error.Eval(context).tolist()
        x = context.get_discrete_state(self._state).get_value().tolist()
        S, s_prev, (outside, failed) = x[0:2], x[2:4], x[6:8]
        s_new, u = [0.0, 0.0], [0.0, 0.0]
        for i in range(2):
            if not math.isfinite(e[i]):
                e[i] = 0.0
            s_new[i] = self._c * e[i] + self._K2 * S[i]
            u[i] = self._g * S[i] + self._Ks * self._switch(s_prev[i])
            if abs(s_prev[i]) > self._phi:
                outside += 1
                failed += abs(s_new[i]) > abs(s_prev[i])
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            [S[0] + e[0], S[1] + e[1]] + s_new + u + [outside, failed])
