"""Brush rotation disturbance (thesis Sec. 5.1.2, Fig. 5.6, Table 5.1, Sec. 5.2 Tables 5.6-5.8).

A rotating roller brush pushes on the wall periodically at its rotation frequency (eccentricity,
density and pattern of the bristles). It is modelled as a per-side displacement of the contact
toward the unit, e_i(t) = A_i sin(phi(t) + phase_i), with the brush angle phi integrated from the
``brush.speed_command`` input. Both sides have the same frequency and different magnitudes
(Fig. 5.6).

Presets: the thesis simulates 3 mm at 100 rpm (Sec. 5.2). The relative sizes of the general,
spiral and V brushes are inferred from the residual force STD with FTIC+DOB+SMC at 0.1 Hz in
Table 5.10 (1.13 : 0.64 : 0.91 N), where the slow wall disturbance is compensated and the brush
dominates: 3.0 mm, 1.70 mm and 2.42 mm.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .config import ConfigError

BRUSH_PRESETS_M = {"none": 0.0, "general": 3.0e-3, "spiral": 3.0e-3 * 0.64 / 1.13,
                   "v": 3.0e-3 * 0.91 / 1.13}


def rpm_to_rad_s(rpm: float) -> float:
    return rpm * 2.0 * math.pi / 60.0


@dataclasses.dataclass
class BrushConfig:
    """Brush disturbance: ``preset`` sets the amplitude unless ``amplitude`` (m) is given."""

    preset: str = "none"
    amplitude: float | None = None
    side_gain: tuple[float, float] = (1.0, 1.0)
    side_phase: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if self.preset not in BRUSH_PRESETS_M:
            raise ConfigError(f"brush.preset must be one of {sorted(BRUSH_PRESETS_M)}, got {self.preset!r}")
        if self.amplitude is not None and self.amplitude < 0:
            raise ConfigError(f"brush.amplitude must be >= 0, got {self.amplitude}")

    @property
    def amplitudes(self) -> np.ndarray:
        base = BRUSH_PRESETS_M[self.preset] if self.amplitude is None else self.amplitude
        return base * np.asarray(self.side_gain, dtype=float)

    @property
    def active(self) -> bool:
        return bool(np.any(self.amplitudes > 0))


class BrushEccentricity(LeafSystem):
    """Per-side contact displacement (2, m) from the brush speed (1, rad/s).

    Discrete state: brush angle phi, updated phi += omega T every period T (rectangle rule).
    """

    def __init__(self, config: BrushConfig, period: float):
        super().__init__()
        self._amp = config.amplitudes
        self._phase = np.asarray(config.side_phase, dtype=float)
        self._period = period
        self.DeclareVectorInputPort("speed", 1)
        self._angle = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Integrate)
        self.DeclareVectorOutputPort("displacement", 2, self.CalcDisplacement,
                                     prerequisites_of_calc={self.xd_ticket()})

    def Integrate(self, context, discrete_state):
        omega = self.get_input_port(0).Eval(context)[0]
        if not math.isfinite(omega):
            omega = 0.0
        phi = context.get_discrete_state(self._angle).GetAtIndex(0)
        discrete_state.get_mutable_vector(self._angle).SetAtIndex(
            0, math.fmod(phi + omega * self._period, 2.0 * math.pi))

    def CalcDisplacement(self, context, output: BasicVector):
        phi = context.get_discrete_state(self._angle).GetAtIndex(0)
        output.SetFromVector(self._amp * np.sin(phi + self._phase))
