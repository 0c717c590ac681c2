"""``StationConfig``: which station, and the parameters of its simulated physics and sensors."""

from __future__ import annotations

import dataclasses
from typing import Literal, Optional

from ..config import ConfigError, load_dataclass
from ..model import thesis
from ..model.contact import ContactConfig
from ..physics.brush import BrushConfig
from ..physics.kinematics import Geometry
from ..physics.sensors import IrConfig, LoadCellConfig


@dataclasses.dataclass
class LinearPlantConfig:
    """The identified plant per side, Pn of Eq. (4.23), with the station's contact
    (``StationConfig.contact``: b1 = be a0 and b0 = ke a0 scale with its damping and stiffness).

    ``a0_scale`` multiplies the nominal a0 = 450 s^-2 per side; the thesis's band is a0 +-2 % and
    b1 +-100 % (the contact's damping within 0-2x the identified 0.062 N s/mm; its stiffness is not
    part of the band). ``kinematics``: ``linearised`` maps nut commands to pad distances with the
    Jacobian at the initial pose (all C++, fast); ``exact`` uses the full forward kinematics (a
    Python system, slower).
    """

    a0_scale: tuple[float, float] = (1.0, 1.0)
    kinematics: Literal["linearised", "exact"] = "linearised"
    servo_mass: float = 5.2   # kg, reflected mass per pad (multibody unit at mid-stroke)
    allow_outside_band: bool = False

    def __post_init__(self):
        if not self.servo_mass > 0:
            raise ConfigError(f"linear.servo_mass must be positive, got {self.servo_mass}")
        if self.allow_outside_band:
            return
        for side in range(2):
            if abs(self.a0_scale[side] - 1) > thesis.PN_BAND["a0"] + 1e-12:
                raise ConfigError(f"linear.a0_scale[{side}]={self.a0_scale[side]} is outside the thesis's "
                                  f"band 1 +- {thesis.PN_BAND['a0']} (set allow_outside_band: true to force)")


@dataclasses.dataclass(frozen=True)
class StationKind:
    """A kind of station: the module whose ``make(config, meshcat=None)`` builds it (``emulated``:
    the one that builds it on an emulated bench, when ``hardware.emulate`` asks for it), and whether
    it is simulated (exports the ``sim.`` ports; its first logged contact-force sample is valid
    from ``first_sample``)."""

    module: str
    simulated: bool
    first_sample: int = 0
    emulated: Optional[str] = None

    def module_for(self, config) -> str:
        return self.emulated if self.emulated and config.hardware.emulate else self.module


# The station kinds. Adding one: a module with ``make(config, meshcat=None)`` and a line here.
STATION_KINDS = {
    "multibody": StationKind("ropeclean_drake.station.multibody", simulated=True, first_sample=1),
    "linear": StationKind("ropeclean_drake.station.linear", simulated=True),
    "hardware": StationKind("ropeclean_drake.hardware.station", simulated=False,
                            emulated="ropeclean_drake.emulator.station"),
}
SIMULATED_KINDS = tuple(name for name, kind in STATION_KINDS.items() if kind.simulated)


@dataclasses.dataclass
class MultibodyStationConfig:
    """What only the multibody station uses: where the drives' gains are designed (default: the
    initial pose) and the wall segments' servo bandwidth."""

    servo_pose: Optional[tuple[float, float]] = None
    wall_bandwidth_hz: float = 50.0

    def __post_init__(self):
        if not self.wall_bandwidth_hz > 0:
            raise ConfigError(f"multibody.wall_bandwidth_hz must be positive, got {self.wall_bandwidth_hz}")


@dataclasses.dataclass
class HardwareStationConfig:
    """What only the hardware station uses: the bench YAML (or a ``BenchConfig`` from code), and
    whether to run against an emulated bench (its wall's disturbance and its clock: ``sync``,
    lock-step and fast, or ``wall``, real time with the bus modelled)."""

    bench: Optional[str] = None
    emulate: bool = False
    emulated_wall: Optional[list] = None
    emulated_clock: str = "sync"

    def __post_init__(self):
        if self.emulated_clock not in ("sync", "wall"):
            raise ConfigError(f"hardware.emulated_clock must be 'sync' or 'wall', got {self.emulated_clock!r}")


@dataclasses.dataclass
class StationConfig:
    """Configuration of a station; ``make_station(config)`` builds it.

    kind: ``multibody`` (Drake MultibodyPlant of the unit and the wall), ``linear`` (the
    identified plant per side, fast) or ``hardware`` (EPOS2 drives and sensors on CAN). The fields
    of one kind only are in its sub-config: ``multibody``, ``linear``, ``hardware``; the rest are
    shared.
    """

    kind: str = "multibody"           # a key of STATION_KINDS
    time_step: float = 1e-3          # s, plant step (multibody) / discretisation (linear)
    control_period: float = 1e-3     # s, sampling of the drives' encoders and the load cells
    monitor_period: float = 0.01     # s, station.status update
    geometry: Optional[str] = None   # YAML file; default models/geometry.yaml
    initial_pose: tuple[float, float] = (0.275, 0.0)   # (x1 m, x2 rad) at t = 0
    initial_force: float = thesis.FORCE_REFERENCE   # N per pad at t = 0 (places the wall)
    contact: ContactConfig = dataclasses.field(default_factory=ContactConfig)   # both simulated stations
    load_cell: LoadCellConfig = dataclasses.field(default_factory=LoadCellConfig)
    ir: IrConfig = dataclasses.field(default_factory=IrConfig)
    brush: BrushConfig = dataclasses.field(default_factory=BrushConfig)
    noise_seed: int = 0              # seed of the sensor-noise sequence (load cells and IR)
    noise_horizon: float = 60.0      # s covered by that sequence (closed-loop runs set their duration); noiseless after
    multibody: MultibodyStationConfig = dataclasses.field(default_factory=MultibodyStationConfig)
    linear: LinearPlantConfig = dataclasses.field(default_factory=LinearPlantConfig)
    hardware: HardwareStationConfig = dataclasses.field(default_factory=HardwareStationConfig)

    def __post_init__(self):
        if self.kind not in STATION_KINDS:
            raise ConfigError(f"station.kind: must be one of {list(STATION_KINDS)}, got {self.kind!r}")
        if not (0 < self.time_step <= 0.01 and 0 < self.control_period <= 0.1 and self.monitor_period > 0):
            raise ConfigError(f"station: time_step must be in (0, 0.01] s and periods positive: "
                              f"time_step={self.time_step}, control_period={self.control_period}")
        if not self.noise_horizon > 0 or isinstance(self.noise_seed, bool) or not isinstance(self.noise_seed, int) \
                or self.noise_seed < 0:
            raise ConfigError(f"station: noise_horizon must be positive and noise_seed a whole number >= 0: "
                              f"noise_horizon={self.noise_horizon}, noise_seed={self.noise_seed!r}")
        if self.initial_force < 0:
            raise ConfigError(f"station.initial_force must be >= 0, got {self.initial_force}")
        if self.contact.disturbance == "plant-input" and self.kind != "linear":
            raise ConfigError(f"station.contact.disturbance 'plant-input' (the thesis's model, F = Pn (u_t + w)) is "
                              f"a model of the linear station; the {self.kind} station's wall pushes the pads")
        be_scale = self.contact.scales()[1]
        if self.kind == "linear" and not self.linear.allow_outside_band and abs(be_scale - 1) > thesis.PN_BAND["b1"] + 1e-12:
            raise ConfigError(f"station.contact.damping {self.contact.damping:g} N s/m puts b1 = be a0 at {be_scale:g} x "
                              f"the identified, outside the thesis's band 1 +- {thesis.PN_BAND['b1']} "
                              "(set linear.allow_outside_band: true to force)")

    @staticmethod
    def from_yaml(path_or_text) -> "StationConfig":
        return load_dataclass(StationConfig, path_or_text, "station")

    def load_geometry(self) -> Geometry:
        return Geometry.from_yaml(self.geometry) if self.geometry else Geometry.default()
