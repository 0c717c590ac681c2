"""Simulated sensors: two load cells and four IR distance sensors (thesis Sec. 2.2.2-2.2.3).

Load cells (CASKOREA DBCM20, one behind each brush): true normal contact force plus a bias,
white Gaussian noise and optional quantisation, sampled at the control period. Bias and noise
are C++ primitives (``RandomSource``, ``Adder``); only quantisation needs a Python system, and
it is added only when a resolution is set.

IR sensors (SHARP, four, at the head's corners): distance along the head normal from each
sensor to the wall, with noise, reported as NaN outside the sensor's valid range (a SHARP
reading there is ambiguous). They update at their own, slower period.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource, Multiplexer, RandomSource
from pydrake.common import RandomDistribution

from .config import ConfigError


@dataclasses.dataclass
class LoadCellConfig:
    noise_std: float = 0.05                 # N, white noise per sample
    offset: tuple[float, float] = (0.0, 0.0)  # N, bias (what tare removes on the bench)
    resolution: float = 0.0                 # N per count; 0 = no quantisation
    capacity: float = 196.0                 # N, rated load (DBCM20: 20 kgf)

    def __post_init__(self):
        if self.noise_std < 0 or self.resolution < 0 or self.capacity <= 0:
            raise ConfigError(f"load_cell: noise_std and resolution must be >= 0 and capacity > 0: {self}")


@dataclasses.dataclass
class IrConfig:
    # Sensor mounts in the head frame: (normal offset, along-head position) in m. Recessed
    # 0.10 m behind the pad centres so the wall is inside the sensors' range in contact.
    mounts: tuple[tuple[float, float], ...] = ((-0.10, 0.60), (-0.10, 0.60), (-0.10, -0.60), (-0.10, -0.60))
    noise_std: float = 0.002    # m
    min_range: float = 0.10     # m (SHARP GP2Y0A21: 10-80 cm)
    max_range: float = 0.80
    period: float = 0.04        # s (GP2Y0A21: one reading per 38 ms)

    def __post_init__(self):
        if len(self.mounts) != 4:
            raise ConfigError(f"ir.mounts needs 4 sensors, got {len(self.mounts)}")
        if not 0 < self.min_range < self.max_range or self.period <= 0 or self.noise_std < 0:
            raise ConfigError(f"ir: need 0 < min_range < max_range, period > 0, noise_std >= 0: {self}")


class Quantizer(LeafSystem):
    """y = resolution * round(u / resolution), elementwise."""

    def __init__(self, size: int, resolution: float):
        super().__init__()
        self._res = resolution
        self.DeclareVectorInputPort("u", size)
        self.DeclareVectorOutputPort("y", size, self.CalcOutput)

    def CalcOutput(self, context, output: BasicVector):
        u = self.get_input_port(0).Eval(context)
        output.SetFromVector(self._res * np.round(u / self._res))


def load_cell_system(config: LoadCellConfig, period: float, initial_force=(0.0, 0.0)) -> AffineSystem:
    """Sampled load cells as one discrete C++ system: y_k = F(t_k) + offset + noise_std * n_k.

    Input [F_true (2), n (2)] with n standard normal; the state holds the last sample (a
    zero-order hold, like the drive's analog input sampled each control period). Before the
    first sample it reads ``initial_force`` + offset: the force the station starts with.
    """
    B = np.hstack([np.eye(2), config.noise_std * np.eye(2)])
    offset = np.asarray(config.offset, float)
    system = AffineSystem(A=np.zeros((2, 2)), B=B, f0=offset, C=np.eye(2),
                          D=np.zeros((2, 4)), y0=np.zeros(2), time_period=period)
    system.configure_default_state(np.asarray(initial_force, float) + offset)
    return system


def add_load_cells(builder, true_force_port, config: LoadCellConfig, period: float, name="load_cell",
                   initial_force=(0.0, 0.0)):
    """Measured forces from the true contact force (see ``load_cell_system``). Returns the port."""
    cells = builder.AddNamedSystem(name, load_cell_system(config, period, initial_force))
    mux = builder.AddNamedSystem(f"{name}_input", Multiplexer([2, 2]))
    builder.Connect(true_force_port, mux.get_input_port(0))
    if config.noise_std > 0:
        noise = builder.AddNamedSystem(f"{name}_noise", RandomSource(RandomDistribution.kGaussian, 2, period))
    else:
        noise = builder.AddNamedSystem(f"{name}_no_noise", ConstantVectorSource(np.zeros(2)))
    builder.Connect(noise.get_output_port(0), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), cells.get_input_port())
    out = cells.get_output_port()
    if config.resolution > 0:
        quant = builder.AddNamedSystem(f"{name}_quantizer", Quantizer(2, config.resolution))
        builder.Connect(out, quant.get_input_port())
        out = quant.get_output_port()
    return out


def ir_distances(mounts, x1: float, x2: float, wall_faces) -> np.ndarray:
    """Distance (m) along the head normal from each IR mount to its side's wall face.

    A mount at head coordinates (n, y) sits at (x1 + n cos x2 + y sin x2, -n sin x2 + y cos x2);
    it looks along the head normal (cos x2, -sin x2); the wall face of the side it faces
    (y > 0: side 1) is the plane x = wall_faces[side].
    """
    c, s = math.cos(x2), math.sin(x2)
    out = np.empty(len(mounts))
    for i, (n, y) in enumerate(mounts):
        px = x1 + n * c + y * s
        py = -n * s + y * c
        face = wall_faces[0] if py >= 0 else wall_faces[1]
        out[i] = (face - px) / c
    return out


class IrSensors(LeafSystem):
    """Four IR distances (m) from the head pose (x1, x2) and the two wall-face positions.

    Input ``pose_and_wall`` (4): [x1, x2, wall_face_1, wall_face_2]. Periodic sampling with
    Gaussian noise; readings outside [min_range, max_range] are NaN.
    """

    def __init__(self, config: IrConfig, seed: int = 7):
        super().__init__()
        self._cfg = config
        self._rng = np.random.default_rng(seed)
        self.DeclareVectorInputPort("pose_and_wall", 4)
        self._state = self.DeclareDiscreteState(np.full(4, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self.Sample)
        self.DeclareInitializationDiscreteUpdateEvent(self.Sample)
        self.DeclareStateOutputPort("distance", self._state)

    def Sample(self, context, discrete_state):
        x1, x2, w1, w2 = self.get_input_port(0).Eval(context)
        d = ir_distances(self._cfg.mounts, x1, x2, (w1, w2))
        noise = self._rng.standard_normal(4) * self._cfg.noise_std
        lo, hi = self._cfg.min_range, self._cfg.max_range
        out = [v + n if lo <= v + n <= hi else math.nan for v, n in zip(d.tolist(), noise.tolist())]
        discrete_state.get_mutable_vector(self._state).SetFromVector(out)
