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
from pydrake.symbolic import MakeVectorVariable, floor, if_then_else, sin
from pydrake.systems.primitives import SymbolicVectorSystem

from ..config import ConfigError
from ..expressions import is_finite

BRUSH_PRESETS_M = {"none": 0.0, "general": 3.0e-3, "spiral": 3.0e-3 * 0.64 / 1.13,
                   "v": 3.0e-3 * 0.91 / 1.13}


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


def brush_eccentricity(config: BrushConfig, period: float) -> SymbolicVectorSystem:
    """Per-side contact displacement (2, m) from the brush speed (1, rad/s): one discrete C++ system.

    State: the brush angle phi, phi += omega T every period T (rectangle rule), kept in [0, 2 pi);
    a non-finite speed counts as 0. Output A_i (sin(phi + phase_i) - sin(phase_i)): the displacement
    from where the brush touched at t = 0, where the station places the wall, so that a station
    starts at rest whatever the phase (an offset A_i sin(phase_i) there would step the wall by up to
    A_i at the first sample, and its backward-difference rate be*A_i/T read 245 N on the linear
    station at 300 rpm). With the phases 0 of the thesis's scenarios nothing changes.
    """
    amp, phase = config.amplitudes, np.asarray(config.side_phase, dtype=float)
    state, inputs, dynamics, output = brush_law(amp, phase, [math.sin(p) for p in phase], period)
    return SymbolicVectorSystem(state=state, input=inputs, dynamics=dynamics, output=output, time_period=period)


def brush_law(amplitudes, phases, sin_phases, period: float):
    """(state, input, dynamics, output) of ``brush_eccentricity``: the brush angle phi, the speed
    omega, phi's next value and A_i (sin(phi + phase_i) - sin(phase_i)). ``amplitudes``, ``phases``
    and ``sin_phases`` (2 each) are numbers, or Variables for a law evaluated over many draws
    (``expressions.vectorized``)."""
    phi = MakeVectorVariable(1, "phi")[0]
    omega = MakeVectorVariable(1, "omega")[0]
    step = phi + if_then_else(is_finite(omega), omega, 0.0) * period
    two_pi = 2.0 * math.pi
    update = step - two_pi * floor(step / two_pi)
    return [phi], [omega], [update], [amplitudes[i] * (sin(phi + phases[i]) - sin_phases[i]) for i in range(2)]
