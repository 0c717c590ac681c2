"""System identification from frequency response, thesis Sec. 4.2.1.1 (Fig. 4.12-4.14, Eq. 4.23).

``frequency_response_experiment`` runs the thesis's experiment on any simulated station: one
side's pad distance is commanded as h0 + A sin(2 pi f t) (default A = 8 mm) through the exact
inverse kinematics, the other side held; after settling, the gain and phase at f are read from
that side's load cell by a single-bin DFT (lock-in) over whole periods.
``fit_two_pole_one_zero`` fits P(s) = (b1 s + b0)/(s^2 + a1 s + a0) to the data by Levy's
linear least squares, refined by non-linear least squares on the relative complex error.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from .. import kinematics, thesis

DEFAULT_FREQS_HZ = (0.1, 0.2, 0.4, 0.7, 1.0, 1.5)


@dataclasses.dataclass
class FrequencyResponse:
    """Measured response (complex, output units per input unit) at ``freqs_hz``."""

    freqs_hz: np.ndarray
    response: np.ndarray

    @property
    def magnitude(self):
        return np.abs(self.response)

    @property
    def phase_deg(self):
        return np.degrees(np.angle(self.response))


@dataclasses.dataclass
class TwoPoleOneZero:
    """P(s) = (b1 s + b0) / (s^2 + a1 s + a0), SI (N/m for position -> force)."""

    b1: float
    b0: float
    a1: float
    a0: float

    def __call__(self, s):
        s = np.asarray(s)
        return (self.b1 * s + self.b0) / (s * s + self.a1 * s + self.a0)

    def frequency_response(self, freqs_hz):
        return self(2j * math.pi * np.asarray(freqs_hz, float))

    def to_control(self):
        import control
        return control.tf([self.b1, self.b0], [1.0, self.a1, self.a0])

    def in_thesis_units(self) -> dict:
        """Coefficients with force in N and position in mm, as printed in Eq. (4.23)."""
        return {"b1": self.b1 / 1000, "b0": self.b0 / 1000, "a1": self.a1, "a0": self.a0}


def thesis_nominal_plant() -> TwoPoleOneZero:
    """Pn of Eq. (4.23) in SI (N/m)."""
    return TwoPoleOneZero(thesis.PN_B1 * 1000, thesis.PN_B0 * 1000, thesis.PN_A1, thesis.PN_A0)


def lock_in(t, y, freq_hz) -> complex:
    """Complex amplitude Y of y ~ Re(Y e^{j w t}) over whole periods of ``freq_hz``.

    Uses the last whole number of periods in ``t``; raises ``ValueError`` with fewer than one.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    period = 1.0 / freq_hz
    n_periods = math.floor((t[-1] - t[0]) / period + 1e-9)
    if n_periods < 1:
        raise ValueError(f"lock-in at {freq_hz} Hz needs at least one whole period; the record is "
                         f"{t[-1] - t[0]:.3f} s long")
    keep = t > t[-1] - n_periods * period + 1e-12
    t, y = t[keep], y[keep]
    phasor = np.exp(-2j * math.pi * freq_hz * t)
    return 2.0 * np.mean((y - y.mean()) * phasor)


def _command_trajectory(geom, pose, side, amplitude, freq, duration, dt):
    from pydrake.trajectories import PiecewisePolynomial
    t = np.arange(0.0, duration + dt, dt)
    h1, h2 = kinematics.ends_from_pose(geom, *pose)
    h = np.tile([h1, h2], (t.size, 1))
    h[:, side] += amplitude * np.sin(2 * math.pi * freq * t)
    q = np.array([kinematics.nuts_from_ends(geom, a, b) for a, b in h])
    return t, h[:, side], PiecewisePolynomial.FirstOrderHold(t, q.T)


def measure_at(station_config, freq_hz: float, amplitude: float = thesis.SYSID_AMPLITUDE_MM * 1e-3,
               side: int = 0, settle_time: float = 1.5, measure_periods: int = 3,
               force_port: str = "load_cell.force_measured") -> complex:
    """Force / pad-distance command (N/m, complex) at one frequency on a simulated station."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource, ZeroOrderHold

    from ..station import make_station

    geom = station_config.load_geometry()
    period = 1.0 / freq_hz
    settle = math.ceil(settle_time / period) * period
    duration = settle + measure_periods * period
    dt = station_config.control_period
    t_cmd, h_cmd, traj = _command_trajectory(geom, station_config.initial_pose, side, amplitude,
                                             freq_hz, duration, dt)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(station_config))
    source = builder.AddSystem(TrajectorySource(traj))
    hold = builder.AddSystem(ZeroOrderHold(dt, 2))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), station.GetInputPort("ball_screw.position_command"))
    for name, size in (("sim.wall_offset", 2), ("brush.speed_command", 1)):
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        builder.Connect(zero.get_output_port(), station.GetInputPort(name))
    log = LogVectorOutput(station.GetOutputPort(force_port), builder, dt)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    data = log.FindLog(simulator.get_context())
    t, force = data.sample_times(), data.data()[side]
    keep = t >= settle - 1e-9
    response = lock_in(t[keep], force[keep], freq_hz)
    command = lock_in(t_cmd[t_cmd >= settle - 1e-9], h_cmd[t_cmd >= settle - 1e-9], freq_hz)
    return response / command


def frequency_response_experiment(station_config, freqs_hz=DEFAULT_FREQS_HZ, **kwargs) -> FrequencyResponse:
    """The experiment of Sec. 4.2.1.1 at each frequency (see ``measure_at`` for the options)."""
    freqs = np.asarray(freqs_hz, float)
    if freqs.size == 0 or np.any(freqs <= 0):
        raise ValueError(f"frequencies must be positive, got {freqs_hz}")
    return FrequencyResponse(freqs, np.array([measure_at(station_config, f, **kwargs) for f in freqs]))


def fit_two_pole_one_zero(freqs_hz, response) -> TwoPoleOneZero:
    """Fit (b1 s + b0)/(s^2 + a1 s + a0) to a complex frequency response.

    Levy's method: N(jw) - H(jw)(a1 jw + a0) = H(jw) (jw)^2 is linear in (b1, b0, a1, a0);
    solved in least squares (weighted by 1/|H| so every point counts alike), then refined by
    minimising the relative complex error |P(jw)/H(jw) - 1| with scipy's least_squares.
    """
    f = np.asarray(freqs_hz, float)
    H = np.asarray(response, complex)
    if f.shape != H.shape or f.size < 3:
        raise ValueError(f"need matching frequency and response arrays with at least 3 points, "
                         f"got {f.shape} and {H.shape}")
    if np.any(~np.isfinite(f)) or np.any(~np.isfinite(H)) or np.any(f <= 0):
        raise ValueError("frequencies must be positive and the data finite")
    s = 2j * math.pi * f
    w = 1.0 / np.abs(H)
    rows = np.column_stack([s, np.ones_like(s), -H * s, -H]) * w[:, None]
    rhs = H * s * s * w
    A = np.vstack([rows.real, rows.imag])
    b = np.concatenate([rhs.real, rhs.imag])
    x0, *_ = np.linalg.lstsq(A, b, rcond=None)
    scale = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)

    def residual(p):
        model = TwoPoleOneZero(*(p * scale))(s)
        r = model / H - 1.0
        return np.concatenate([r.real, r.imag])

    sol = least_squares(residual, x0 / scale, method="lm", xtol=1e-14, ftol=1e-14)
    return TwoPoleOneZero(*(sol.x * scale))
