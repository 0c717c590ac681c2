"""System identification from frequency response, thesis Sec. 4.2.1.1 (Fig. 4.12-4.14, Eq. 4.23).

``frequency_response_experiment`` runs the thesis's experiment on any simulated station: one
side's pad distance is commanded as h0 + A sin(2 pi f t) (default A = 8 mm) through the exact
inverse kinematics, the other side held; after settling, the gain and phase at f are read from
that side's load cell by a single-bin DFT (lock-in) over whole periods.
``fit_two_pole_one_zero`` fits P(s) = (b1 s + b0)/(s^2 + a1 s + a0) to the data by Levy's
linear least squares, refined by non-linear least squares on the relative complex error.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import control
import numpy as np
import scipy.signal
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial
from scipy.optimize import least_squares, minimize

from ..model import loops, thesis
from ..model.units import MM_PER_M
from ..physics import kinematics
from ..station import make_station

DEFAULT_FREQS_HZ = (0.1, 0.2, 0.4, 0.7, 1.0, 1.5)
COEFFICIENTS = ("b1", "b0", "a1", "a0")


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
        return control.tf([self.b1, self.b0], [1.0, self.a1, self.a0])

    def in_thesis_units(self) -> dict:
        """Coefficients with force in N and position in mm, as printed in Eq. (4.23)."""
        return {"b1": self.b1 / MM_PER_M, "b0": self.b0 / MM_PER_M, "a1": self.a1, "a0": self.a0}


def thesis_nominal_plant() -> TwoPoleOneZero:
    """Pn of Eq. (4.23) in SI (N/m)."""
    return TwoPoleOneZero(*loops.pn_coefficients())


THESIS_FAMILY = {"a1": loops.pn_coefficients()[2], "b0": loops.pn_coefficients()[1]}   # held fixed in Eq. (4.23)


def inside_thesis_band(model: TwoPoleOneZero) -> dict:
    """Where ``model`` sits in the band of Eq. (4.23): relative deviation of b1 and a0 from the
    nominal against the band's half-widths (b1 +-100 %, a0 +-2 %)."""
    pn = thesis_nominal_plant()
    out = {}
    for name, half in thesis.PN_BAND.items():
        dev = getattr(model, name) / getattr(pn, name) - 1
        out[name] = {"deviation": float(dev), "half_width": half, "inside": abs(dev) <= half}
    return out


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


def command_trajectory(geom, pose, side, amplitude, freq, duration, dt):
    """(times, pad-distance commands, nut-command trajectory) of the 8 mm sine experiment: side
    ``side`` (0 or 1) of the unit at ``pose`` moved by ``amplitude`` m at ``freq`` Hz, sampled at ``dt``."""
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
    geom = station_config.load_geometry()
    period = 1.0 / freq_hz
    settle = math.ceil(settle_time / period) * period
    duration = settle + measure_periods * period
    dt = station_config.control_period
    t_cmd, h_cmd, traj = command_trajectory(geom, station_config.initial_pose, side, amplitude,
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
    # Ctrl-C reaches only the main thread; elsewhere skip the per-step check, which takes the GIL
    simulator.AdvanceTo(duration, interruptible=threading.current_thread() is threading.main_thread())
    data = log.FindLog(simulator.get_context())
    t, force = data.sample_times(), data.data()[side]
    keep = t >= settle - 1e-9
    response = lock_in(t[keep], force[keep], freq_hz)
    command = lock_in(t_cmd[t_cmd >= settle - 1e-9], h_cmd[t_cmd >= settle - 1e-9], freq_hz)
    return response / command


def frequency_response_experiment(station_config, freqs_hz=DEFAULT_FREQS_HZ, threads: int = 1,
                                  progress=None, **kwargs) -> FrequencyResponse:
    """The experiment of Sec. 4.2.1.1 at each frequency (see ``measure_at`` for the options), in
    ``threads`` threads (a station's loop has no Python system, so its runs go in parallel; the
    result does not depend on ``threads``); ``progress(f)`` is told each frequency measured."""
    freqs = np.asarray(freqs_hz, float)
    if freqs.size == 0 or np.any(freqs <= 0):
        raise ValueError(f"frequencies must be positive, got {freqs_hz}")
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    with ThreadPoolExecutor(max_workers=threads) as pool:
        def measure(f):
            value = measure_at(station_config, f, **kwargs)
            if progress is not None:
                progress(f)
            return value
        response = list(pool.map(measure, freqs))
    return FrequencyResponse(freqs, np.array(response))


def fit_two_pole_one_zero(freqs_hz, response, delay: float = 0.0, fixed: dict | None = None) -> TwoPoleOneZero:
    """Fit (b1 s + b0)/(s^2 + a1 s + a0) to a complex frequency response.

    ``delay`` (s): a known pure delay in the data (e.g. the 2.5 control steps of a sampled
    experiment, see the stations' calibration) taken out before fitting. ``fixed``: coefficients
    held at given values (SI), e.g. the thesis's family of Eq. (4.23) fixes a1 and b0.

    Levy's method: N(jw) - H(jw)(a1 jw + a0) = H(jw) (jw)^2 is linear in (b1, b0, a1, a0);
    solved in least squares (weighted by 1/|H| so every point counts alike), then refined by
    minimising the relative complex error |P(jw)/H(jw) - 1| with scipy's least_squares.
    Noise-free data are recovered to rounding; how well noisy data pin the coefficients depends
    on the frequencies: the thesis's 0.1-1.5 Hz lies below the poles (about 3.4 Hz), and there
    1 % noise moves the free fit's coefficients by tens of percent (``examples/sysid_fit.py``).
    """
    f = np.asarray(freqs_hz, float)
    H = np.asarray(response, complex)
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in COEFFICIENTS]
    if unknown:
        raise ValueError(f"fixed coefficients must be among {COEFFICIENTS}, got {unknown}")
    free = [k for k in COEFFICIENTS if k not in fixed]
    if f.shape != H.shape or f.size < max(len(free), 2):
        raise ValueError(f"need matching frequency and response arrays with at least {max(len(free), 2)} points, "
                         f"got {f.shape} and {H.shape}")
    if np.any(~np.isfinite(f)) or np.any(~np.isfinite(H)) or np.any(f <= 0):
        raise ValueError("frequencies must be positive and the data finite")
    H = H * np.exp(2j * math.pi * f * delay)
    s = 2j * math.pi * f
    w = 1.0 / np.abs(H)
    columns = {"b1": s, "b0": np.ones_like(s), "a1": -H * s, "a0": -H}
    rhs = H * s * s
    for k, v in fixed.items():
        rhs = rhs - columns[k] * v
    rows = np.column_stack([columns[k] for k in free]) * w[:, None]
    A = np.vstack([rows.real, rows.imag])
    b = np.concatenate([(rhs * w).real, (rhs * w).imag])
    x0, *_ = np.linalg.lstsq(A, b, rcond=None)
    scale = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)

    def model(p):
        values = dict(fixed)
        values.update(zip(free, p * scale))
        return TwoPoleOneZero(**values)

    def residual(p):
        r = model(p)(s) / H - 1.0
        return np.concatenate([r.real, r.imag])

    sol = least_squares(residual, x0 / scale, method="lm" if 2 * f.size >= len(free) else "trf",
                        xtol=1e-14, ftol=1e-14)
    return model(sol.x)


def coefficient_bands(models) -> dict:
    """Median and relative half-width of each coefficient over identified models (Eq. 4.23 style).

    Returns {name: {"nominal", "min", "max", "half_width"}}, half_width = (max - min) / 2 / nominal."""
    if len(models) < 2:
        raise ValueError("bands need at least two identified models")
    out = {}
    for name in COEFFICIENTS:
        v = np.array([getattr(m, name) for m in models])
        nominal = float(np.median(v))
        out[name] = {"nominal": nominal, "min": float(v.min()), "max": float(v.max()),
                     "half_width": float((v.max() - v.min()) / 2 / abs(nominal))}
    return out


def relative_deviation(models, nominal: TwoPoleOneZero, w) -> np.ndarray:
    """max over models of |(P - Pn)/Pn| at each w (rad/s): the left side of Eq. (4.26)."""
    pn = nominal(1j * np.asarray(w))
    return np.max([np.abs(m(1j * np.asarray(w)) / pn - 1) for m in models], axis=0)


def fit_uncertainty_weight(models, nominal: TwoPoleOneZero, w=None):
    """A weight W2(s) = k (1 + s/z)/(1 + s/p) with |W2(jw)| >= max |(P - Pn)/Pn| (Eq. 4.26).

    Fitted on a log grid: the smallest weight (least-squares on log-magnitude excess) that bounds
    the data everywhere, by scipy's SLSQP. Returns the python-control transfer function."""
    w = np.logspace(-2, 3, 200) if w is None else np.asarray(w, float)
    target = np.maximum(relative_deviation(models, nominal, w), 1e-6)

    def mag(p):
        k, z, pole = np.exp(p)
        return k * np.abs(1 + 1j * w / z) / np.abs(1 + 1j * w / pole)

    def cost(p):
        return float(np.mean((np.log(mag(p)) - np.log(target)) ** 2))

    x0 = np.log([target[0], 1.0, 100.0])
    res = minimize(cost, x0, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda p: np.log(mag(p)) - np.log(target)}],
                   options={"maxiter": 500, "ftol": 1e-12})
    k, z, pole = np.exp(res.x)
    W2 = control.tf([k / z, k], [1 / pole, 1])
    if np.any(np.abs(W2(1j * w)) < target * (1 - 1e-6)):
        scale = float(np.max(target / np.abs(W2(1j * w))))
        W2 = W2 * scale
    return W2


REQUIRED_LOG_COLUMNS = ("time", "command_1", "force_1")


def load_bench_log(path):
    """(t, command (N, 2), force (N, 2)) from a bench log CSV with a header.

    Columns: time (s), command_1, command_2 (m, pad-distance commands), force_1, force_2 (N);
    side 2 may be absent. Clear errors for a missing column, a non-numeric or NaN value, and a
    time column that is not strictly increasing."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"bench log {str(path)!r} does not exist")
    with path.open(newline="") as handle:
        reader = csv.DictReader(line for line in handle if not line.startswith("#"))
        columns = reader.fieldnames or []
        missing = [c for c in REQUIRED_LOG_COLUMNS if c not in columns]
        if missing:
            raise ValueError(f"{path.name}: missing column(s) {missing}; need {list(REQUIRED_LOG_COLUMNS)} "
                             f"(and optionally command_2, force_2); found {columns}")
        rows = list(reader)
    sides = 2 if "command_2" in columns and "force_2" in columns else 1
    try:
        t = np.array([float(r["time"]) for r in rows])
        cmd = np.array([[float(r[f"command_{i + 1}"]) for i in range(sides)] for r in rows])
        force = np.array([[float(r[f"force_{i + 1}"]) for i in range(sides)] for r in rows])
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path.name}: non-numeric value: {err}") from err
    for name, data in (("time", t), ("command", cmd), ("force", force)):
        bad = ~np.isfinite(data)
        if bad.any():
            row = int(np.argwhere(bad)[0][0]) + 2
            raise ValueError(f"{path.name}: NaN or infinite {name} on line {row}")
    if t.size < 16:
        raise ValueError(f"{path.name}: only {t.size} samples")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{path.name}: time is not strictly increasing at line {int(np.argmax(np.diff(t) <= 0)) + 3}")
    return t, cmd, force


def response_from_log(t, command, force, freqs_hz=None, min_periods: float = 3.0, side: int = 0,
                      min_coherence: float = 0.9) -> FrequencyResponse:
    """Frequency response force / command from a log.

    With ``freqs_hz`` (a log of one or several superposed excitation sines): a joint linear
    least-squares fit of a cos/sin pair per frequency plus an offset, to command and force (no
    leakage between the sines); the log must hold ``min_periods`` periods of each. Without: Welch's cross-spectral estimate H = P_uy / P_uu, keeping the bins whose
    coherence exceeds ``min_coherence`` (a broadband excitation)."""
    t = np.asarray(t, float)
    u = np.asarray(command, float).reshape(t.size, -1)[:, side]
    y = np.asarray(force, float).reshape(t.size, -1)[:, side]
    span = t[-1] - t[0]
    if freqs_hz is not None:
        freqs = np.asarray(freqs_hz, float)
        short = [float(f) for f in freqs if f * span < min_periods]
        if short:
            raise ValueError(f"log of {span:.1f} s holds fewer than {min_periods:g} periods at {short} Hz")
        basis = np.column_stack([np.ones_like(t)] + [g(2 * math.pi * f * t) for f in freqs for g in (np.cos, np.sin)])
        cu, *_ = np.linalg.lstsq(basis, u, rcond=None)
        cy, *_ = np.linalg.lstsq(basis, y, rcond=None)
        phasor = lambda c, k: c[1 + 2 * k] - 1j * c[2 + 2 * k]
        response = []
        for k, f in enumerate(freqs):
            U = phasor(cu, k)
            if abs(U) < 1e-12 * (np.abs(u).max() + 1e-300):
                raise ValueError(f"the command holds no excitation at {f} Hz")
            response.append(phasor(cy, k) / U)
        return FrequencyResponse(freqs, np.array(response))
    dt = float(np.mean(np.diff(t)))
    nperseg = min(len(t), int(2 ** np.floor(np.log2(len(t) / 4))))
    if nperseg < 16:
        raise ValueError("log too short for a spectral estimate")
    f, Puu = scipy.signal.welch(u - u.mean(), fs=1 / dt, nperseg=nperseg)
    _, Puy = scipy.signal.csd(u - u.mean(), y - y.mean(), fs=1 / dt, nperseg=nperseg)
    _, coh = scipy.signal.coherence(u, y, fs=1 / dt, nperseg=nperseg)
    keep = (f > 0) & (coh > min_coherence)
    if keep.sum() < 3:
        raise ValueError("fewer than 3 frequency bins with coherence above "
                         f"{min_coherence}: excite the unit more broadly or give --freqs")
    return FrequencyResponse(f[keep], Puy[keep] / Puu[keep])
