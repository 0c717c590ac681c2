"""Platform-wall disturbances feeding ``sim.wall_offset`` (thesis Sec. 5.1-5.3).

A disturbance is a sum of components, each acting on the wall's translation toward the unit
(``channel: offset``, m) or its rotation (``channel: angle``, rad): steps (Table 5.2, 5.11),
ramps, sines (Table 5.3-5.4), and replays of a logged platform-wall distance (Fig. 5.2). The
sum is evaluated once on a fine time grid with numpy and handed to Drake as a C++
``TrajectorySource`` (linear interpolation between 1 ms samples: error below 1e-7 m for the
thesis's sines), so the simulation's hot path has no Python in it.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..config import ConfigError, load_dataclass

CHANNELS = {"offset": 0, "angle": 1}


@dataclasses.dataclass
class DisturbanceComponent:
    """One term of the wall disturbance.

    kind: ``step`` (amplitude from ``start``, rising linearly over ``rise_time``: an ideal step
    has an infinite rate, and the contact damping be * wdot would make its force infinite), ``ramp`` (``rate`` per s from ``start`` to
    ``stop``), ``sine`` (amplitude sin(2 pi f (t - start) + phase) from ``start``, until
    ``stop``), ``log`` (``file``: CSV with a time column and a value column, replayed from
    ``start``, times scaled by ``time_scale`` and values by ``scale``).
    """

    kind: Literal["step", "ramp", "sine", "log"] = "step"
    channel: Literal["offset", "angle"] = "offset"
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    rate: float = 0.0
    start: float = 0.0
    stop: Optional[float] = None
    file: Optional[str] = None
    time_column: str = "time"
    value_column: str = "distance"
    scale: float = 1.0
    time_scale: float = 1.0
    subtract_first: bool = True
    rise_time: float = 0.02

    def __post_init__(self):
        if self.kind == "sine" and not self.frequency > 0:
            raise ConfigError(f"sine disturbance needs a positive frequency, got {self.frequency}")
        if self.kind == "log" and not self.file:
            raise ConfigError("log disturbance needs 'file'")
        if self.rise_time < 0:
            raise ConfigError(f"step rise_time must be >= 0, got {self.rise_time}")
        if self.stop is not None and self.stop < self.start:
            raise ConfigError(f"disturbance stop={self.stop} is before start={self.start}")
        self._log = None

    def _load_log(self, base_dir: Optional[Path]):
        if self._log is None:
            path = Path(self.file)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            self._log = load_distance_log(path, self.time_column, self.value_column)
        return self._log

    def evaluate(self, t: np.ndarray, base_dir: Optional[Path] = None) -> np.ndarray:
        """The component's value at times ``t`` (s), in m or rad."""
        t = np.asarray(t, dtype=float)
        active = t >= self.start
        if self.stop is not None:
            active &= t <= self.stop
        tau = t - self.start
        if self.kind == "step":
            if self.rise_time <= 0:
                return np.where(t >= self.start, self.amplitude, 0.0)
            return self.amplitude * np.clip(tau / self.rise_time, 0.0, 1.0)
        if self.kind == "ramp":
            end = (self.stop if self.stop is not None else np.inf) - self.start
            return self.rate * np.clip(tau, 0.0, end)
        if self.kind == "sine":
            return np.where(active, self.amplitude * np.sin(2 * math.pi * self.frequency * tau + self.phase), 0.0)
        times, values = self._load_log(base_dir)
        values = (values - values[0]) if self.subtract_first else values
        lt = (times - times[0]) * self.time_scale
        out = self.scale * np.interp(tau, lt, values, left=values[0], right=values[-1])
        return np.where(t >= self.start, out, self.scale * values[0])


def load_distance_log(path: Path, time_column: str = "time", value_column: str = "distance"):
    """(times, values) from a CSV log with a header; clear errors for what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"distance log {str(path)!r} does not exist")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            raise ConfigError(f"{path}: empty file")
        for col in (time_column, value_column):
            if col not in reader.fieldnames:
                raise ConfigError(f"{path}: missing column {col!r} (columns: {reader.fieldnames})")
        rows = list(reader)
    short = next((i for i, r in enumerate(rows) if r[time_column] is None or r[value_column] is None), None)
    if short is not None:
        raise ConfigError(f"{path}: data row {short + 1} has fewer columns than the header")
    try:
        times = np.array([float(r[time_column]) for r in rows])
        values = np.array([float(r[value_column]) for r in rows])
    except ValueError as err:
        raise ConfigError(f"{path}: non-numeric value: {err}") from err
    if len(times) < 2:
        raise ConfigError(f"{path}: needs at least two samples")
    bad = ~np.isfinite(times) | ~np.isfinite(values)
    if bad.any():
        raise ConfigError(f"{path}: NaN or infinite value at data row {int(np.argmax(bad)) + 1}")
    if np.any(np.diff(times) <= 0):
        row = int(np.argmax(np.diff(times) <= 0)) + 2
        raise ConfigError(f"{path}: time column {time_column!r} is not strictly increasing at data row {row}")
    return times, values


@dataclasses.dataclass
class Disturbance:
    """A sum of components; ``evaluate(t)`` gives (N, 2) [offset m, angle rad]."""

    components: list[DisturbanceComponent] = dataclasses.field(default_factory=list)
    base_dir: Optional[str] = None   # where relative log files are looked up

    @staticmethod
    def from_data(data, path: str = "disturbance") -> "Disturbance":
        if isinstance(data, Disturbance):
            return data
        if isinstance(data, list):
            data = {"components": data}
        return load_dataclass(Disturbance, data, path)

    def evaluate(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((t.size, 2))
        base = Path(self.base_dir) if self.base_dir else None
        for comp in self.components:
            out[:, CHANNELS[comp.channel]] += comp.evaluate(t, base)
        return out

    def breaks(self) -> list[float]:
        """Times of steps, where the sampled trajectory must jump exactly."""
        return sorted({c.start for c in self.components if c.kind == "step" and c.rise_time <= 0})

    def trajectory(self, duration: float, dt: float = 1e-3) -> PiecewisePolynomial:
        """Linear interpolation of the disturbance on [0, duration] (steps kept sharp)."""
        t, values = self.samples(duration, dt)
        return PiecewisePolynomial.FirstOrderHold(t, values.T)

    def samples(self, duration: float, dt: float = 1e-3) -> tuple:
        """(breaks, values (N, 2)) that ``trajectory`` interpolates."""
        n = max(int(math.ceil(duration / dt)), 1)
        t = np.linspace(0.0, n * dt, n + 1)
        jumps = [b for b in self.breaks() if 0.0 < b < t[-1]]
        if jumps:
            eps = 1e-7
            t = np.unique(np.concatenate([t, np.array(jumps) - eps, np.array(jumps)]))
        return t, self.evaluate(t)


def add_disturbance_source(builder, disturbance: Disturbance, duration: float, dt: float = 1e-3,
                           name: str = "wall_disturbance"):
    """A C++ ``TrajectorySource`` playing ``disturbance``; returns its output port (size 2)."""
    source = builder.AddNamedSystem(name, TrajectorySource(disturbance.trajectory(duration, dt)))
    return source.get_output_port(0)


def wall_map(geom) -> np.ndarray:
    """Per-side wall displacement toward the unit from [offset (m), angle (rad)]: w_i = u +- d phi.

    The wall angle is applied as a differential displacement of the two segments (small-angle:
    d phi vs d sin phi differs by 0.06 % at the thesis's 3.5 deg)."""
    return np.array([[1.0, geom.d], [1.0, -geom.d]])
