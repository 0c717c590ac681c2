"""Simulated sensors: two load cells and four IR distance sensors (thesis Sec. 2.2.2-2.2.3).

Load cells (CASKOREA DBCM20, one behind each brush): true normal contact force plus a bias,
white Gaussian noise and optional quantisation, sampled at the control period.

IR sensors (SHARP, four, at the head's corners): distance along the head normal from each
sensor to the wall, with noise, reported as NaN outside the sensor's valid range (a SHARP
reading there is ambiguous). They update at their own, slower period.

Everything here evaluates in C++: the load cells are one discrete ``AffineSystem``, the IR
sensors and the quantiser ``SymbolicVectorSystem``s, and the noise of both comes from one seeded
sequence drawn once with numpy and played by ``TrajectorySource``s (``sensor_noise_sources``),
so a run is reproducible from its seed and a sample costs what a table look-up costs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake import symbolic
from pydrake.symbolic import MakeVectorVariable, floor, if_then_else, logical_and
from pydrake.systems.primitives import (
    AffineSystem,
    Multiplexer,
    SymbolicVectorSystem,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from ..config import ConfigError
from ..expressions import nan_unless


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


def sensor_noise_sources(load_cell_period: float, ir_period: float, horizon: float, seed: int):
    """(load-cell noise, IR noise): standard-normal samples, 2 every ``load_cell_period`` and 4 every
    ``ir_period``, for ``horizon`` seconds, then zero. Drawn once from
    ``numpy.random.default_rng(seed)`` (load cells first) and held between samples by C++
    ``TrajectorySource``s: about 0.3 us a step, against 10 us a sample for ``RandomSource``."""
    return tuple(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, values))
                 for breaks, values in sensor_noise_samples(load_cell_period, ir_period, horizon, seed))


def sensor_noise_samples(load_cell_period: float, ir_period: float, horizon: float, seed: int) -> tuple:
    """The samples ``sensor_noise_sources`` plays: ((breaks, values (2, n + 1)) of the load cells,
    (breaks, values (4, m + 1)) of the IR sensors), each value held from its break to the next."""
    rng = np.random.default_rng(seed)
    out = []
    for period, rows in ((load_cell_period, 2), (ir_period, 4)):
        n = max(int(math.ceil(horizon / period)), 1)
        values = rng.standard_normal((rows, n + 1))
        values[:, -1] = 0.0
        out.append((np.arange(n + 1) * period, values))
    return tuple(out)


def quantizer_system(size: int, resolution: float) -> SymbolicVectorSystem:
    """y = resolution * round(u / resolution), elementwise (halves round up)."""
    u = MakeVectorVariable(size, "u")
    return SymbolicVectorSystem(input=u, output=quantizer_law(u, resolution))


def quantizer_law(u, resolution: float) -> np.ndarray:
    """The outputs of ``quantizer_system`` for the inputs ``u``."""
    return np.array([resolution * floor(v / resolution + 0.5) for v in u])


def load_cell_system(config: LoadCellConfig, period: float, initial_force=(0.0, 0.0),
                     ) -> AffineSystem:
    """Sampled load cells as one discrete C++ system: y_k = F(t_k) + offset + noise_std * n_k.

    Input [F_true (2), n (2)] with n standard normal (``sensor_noise_sources``); the state holds the last sample (a
    zero-order hold, like the drive's analog input sampled each control period). Before the
    first sample it reads ``initial_force`` + offset: the force the station starts with.
    """
    B = np.hstack([np.eye(2), config.noise_std * np.eye(2)])
    offset = np.asarray(config.offset, float)
    system = AffineSystem(A=np.zeros((2, 2)), B=B, f0=offset, C=np.eye(2),
                          D=np.zeros((2, 4)), y0=np.zeros(2), time_period=period)
    system.configure_default_state(np.asarray(initial_force, float) + offset)
    return system


def add_load_cells(builder, true_force_port, config: LoadCellConfig, period: float, noise_port,
                   name="load_cell", initial_force=(0.0, 0.0)):
    """Measured forces from the true contact force and ``noise_port`` (2, ``sensor_noise_sources``).
    Returns the port."""
    cells = builder.AddNamedSystem(name, load_cell_system(config, period, initial_force))
    mux = builder.AddNamedSystem(f"{name}_input", Multiplexer([2, 2]))
    builder.Connect(true_force_port, mux.get_input_port(0))
    builder.Connect(noise_port, mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), cells.get_input_port())
    out = cells.get_output_port()
    if config.resolution > 0:
        quant = builder.AddNamedSystem(f"{name}_quantizer", quantizer_system(2, config.resolution))
        builder.Connect(out, quant.get_input_port())
        out = quant.get_output_port()
    return out


def ir_distances(mounts, x1, x2, wall_faces, sin=math.sin, cos=math.cos, choose=None):
    """Distance (m) along the head normal from each IR mount to its side's wall face.

    A mount at head coordinates (n, y) sits at (x1 + n cos x2 + y sin x2, -n sin x2 + y cos x2);
    it looks along the head normal (cos x2, -sin x2); the wall face of the side it faces
    (y > 0: side 1) is the plane x = wall_faces[side]. ``sin``, ``cos`` and ``choose(cond, a, b)``
    default to floats; pass pydrake.symbolic's to build expressions.
    """
    choose = choose or (lambda cond, a, b: a if cond else b)
    c, s = cos(x2), sin(x2)
    out = []
    for n, y in mounts:
        px = x1 + n * c + y * s
        py = -n * s + y * c
        out.append((choose(py >= 0, wall_faces[0], wall_faces[1]) - px) / c)
    return np.array(out)


def ir_sensor_system(config: IrConfig, initial_reading) -> SymbolicVectorSystem:
    """The four IR distances (m) as one discrete C++ system sampled every ``config.period``.

    Input [x1, x2, wall_face_1, wall_face_2, n (4)], n standard normal (``sensor_noise_sources``); a reading outside
    [min_range, max_range] is NaN. The state holds the reading minus ``initial_reading`` (the
    noiseless reading at the initial pose), so that before the first sample the sensors read
    the initial pose, not zero."""
    state, inputs, dynamics, output = ir_sensor_law(config, np.asarray(initial_reading, float))
    return SymbolicVectorSystem(state=state, input=inputs, dynamics=dynamics, output=output,
                                time_period=config.period)


def ir_sensor_law(config: IrConfig, initial_reading):
    """(state, input, dynamics, output) of ``ir_sensor_system``; ``initial_reading`` (4) numbers, or
    Variables for a law evaluated over many draws (``expressions.vectorized``)."""
    x = MakeVectorVariable(4, "ir")
    u = MakeVectorVariable(8, "u")
    n = u[4:]
    d0 = initial_reading
    d = ir_distances(config.mounts, u[0], u[1], (u[2], u[3]), sin=symbolic.sin, cos=symbolic.cos, choose=if_then_else)
    lo, hi = config.min_range, config.max_range
    update = []
    for i in range(4):
        v = d[i] + config.noise_std * n[i]
        update.append(nan_unless(logical_and(v >= lo, v <= hi), v - d0[i]))
    return list(x), list(u), update, [x[i] + d0[i] for i in range(4)]
