"""``BenchConfig``: the real (or emulated) bench, loaded from ``hardware/bench.yaml``."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

from ..config import ConfigError, load_dataclass
from ..safety import SafetyConfig

REPO_DIR = Path(__file__).resolve().parent.parent.parent


MOTOR_TYPES = {"brushed_dc": 1, "ec_sinusoidal": 10, "ec_block": 11}   # 0x6402 (EPOS2 Firmware Specification)


@dataclasses.dataclass
class MotorConfig:
    """Motor data of 0x6402 and 0x6410 (the thesis names no motor: a maxon RE 40, 24 V, brushed, is
    assumed). The output current limit bounds the force a screw can push (``screw_force``)."""
    type: Literal["brushed_dc", "ec_sinusoidal", "ec_block"] = "brushed_dc"
    continuous_current_ma: int = 1500
    output_current_ma: int = 2000
    pole_pairs: int = 1
    max_speed_rpm: int = 12000
    torque_constant: float = 0.0302    # N m / A (RE 40 24 V: 30.2 mN m/A)

    @property
    def type_code(self) -> int:
        return MOTOR_TYPES[self.type]


@dataclasses.dataclass
class RegulatorConfig:
    """The EPOS2's current, velocity and position regulator gains (0x60F6, 0x60F9, 0x60FB) as tuned
    in EPOS Studio. Bring-up always reads and logs them; a value given here is verified (refused
    when the drive holds another). ``None``: not checked."""
    current_p: int | None = None
    current_i: int | None = None
    velocity_p: int | None = None
    velocity_i: int | None = None
    position_p: int | None = None
    position_i: int | None = None
    position_d: int | None = None

    OBJECTS = {"current_p": (0x60F6, 1), "current_i": (0x60F6, 2), "velocity_p": (0x60F9, 1),
               "velocity_i": (0x60F9, 2), "position_p": (0x60FB, 1), "position_i": (0x60FB, 2),
               "position_d": (0x60FB, 3)}


@dataclasses.dataclass
class IdentityConfig:
    """What 0x1018 must read: maxon's vendor id and the EPOS2 70/10's product code (the maker's EDS)."""
    vendor_id: int = 0x000000FB
    product_code: int = 0x64200000


@dataclasses.dataclass
class HomingConfig:
    """Homing Mode (0x6060 = 6) of each screw drive before the position is trusted."""
    method: int = 23              # 0x6098: home switch, positive speed (the switch sits at the retracted pose)
    speed: float = 0.05           # m/s nut speed toward the stop (0x6099/1)
    zero_speed: float = 0.01      # m/s nut speed off the stop (0x6099/2)
    acceleration: float = 2.0     # m/s^2 (0x609A)
    current_threshold_ma: int = 1500   # 0x2080 (current-threshold methods): at most the output current limit
    offset: float = 0.0           # m moved off the switch after it is found (0x607C)
    position: float = 0.5531      # m: the nut position the drive then reads (0x2081)
    timeout: float = 6.0          # s
    switch_input: int = 4         # the digital input the home switch is wired to (0x2070 sub n = home switch)
    switch_active: Literal["high", "low"] = "high"      # its polarity (0x2071/3 bit 2)
    encoder_polarity: Literal["normal", "inverted"] = "normal"   # 0x2210/4 bit 0
    jog: float = 0.02             # m: the jog away from the switch before homing, its direction checked
    max_travel: float = 0.08      # m the search may run; over it the bring-up stops the screw
    end_stop_clearance: float = 0.063   # m from the switch's edge to the end stop beyond it (measured on the unit)

    def __post_init__(self):
        if not 1 <= self.switch_input <= 9:
            raise ConfigError(f"drives.homing.switch_input = {self.switch_input}: the EPOS2 70/10 has inputs 1..9")
        if not (self.jog > 0 and self.max_travel > 0 and self.timeout > 0 and self.speed > 0):
            raise ConfigError("drives.homing: jog, max_travel, timeout and speed must be positive")
        if self.max_travel - self.jog >= self.end_stop_clearance:
            raise ConfigError(
                f"drives.homing.max_travel = {self.max_travel:g} m: a switch that never trips would let a nut parked at "
                f"the switch run {self.max_travel - self.jog:g} m past it (max_travel - jog), into the end stop "
                f"{self.end_stop_clearance:g} m beyond it; make max_travel - jog smaller than end_stop_clearance")


@dataclasses.dataclass
class DriveConfig:
    object_dictionary: str = "hardware/epos2_70_10.eds"
    screw_nodes: tuple[int, int] = (1, 2)
    brush_node: int = 3
    heartbeat_ms: int = 50
    heartbeat_timeout_factor: float = 3.0
    master_node_id: int = 127
    master_heartbeat_ms: int = 20
    consumer_heartbeat_ms: int = 100
    sdo_timeout: float = 0.3
    encoder_pulses: int = 500
    gear_ratio: float = 4.8
    lead: float = 0.01
    brush_gear_ratio: float = 10.0
    following_error: float = 0.015
    max_acceleration: float = 20.0
    brush_ramp: float = 0.5
    screw_efficiency: float = 0.9      # ball screw and gearhead together: force = torque 2 pi gear / lead x this
    commissioned: bool = False         # true: motor, sensor and regulator data only read and verified, never written
    serial_numbers: dict[int, int] | None = None   # node id -> 0x1018/4: swapped node switches are refused
    motor: MotorConfig = dataclasses.field(default_factory=MotorConfig)
    identity: IdentityConfig = dataclasses.field(default_factory=IdentityConfig)
    homing: HomingConfig = dataclasses.field(default_factory=HomingConfig)
    regulators: RegulatorConfig = dataclasses.field(default_factory=RegulatorConfig)

    def __post_init__(self):
        ids = list(self.screw_nodes) + [self.brush_node]
        if len(set(ids)) != 3 or any(not 1 <= i <= 127 for i in ids):
            raise ConfigError(f"drives: node ids must be three distinct values in 1..127, got {ids}")
        if self.master_node_id in ids or not 1 <= self.master_node_id <= 127:
            raise ConfigError(f"drives.master_node_id = {self.master_node_id} must be in 1..127 and not a drive's id")
        if not (self.encoder_pulses > 0 and self.gear_ratio > 0 and self.lead > 0 and self.heartbeat_ms > 0):
            raise ConfigError("drives: encoder_pulses, gear_ratio, lead and heartbeat_ms must be positive")
        if not 0 < self.master_heartbeat_ms < self.consumer_heartbeat_ms:
            raise ConfigError(f"drives: the drives' consumer heartbeat time ({self.consumer_heartbeat_ms} ms) must "
                              f"exceed the master's heartbeat period ({self.master_heartbeat_ms} ms)")
        if not (self.following_error > 0 and self.max_acceleration > 0 and self.brush_ramp > 0):
            raise ConfigError("drives: following_error, max_acceleration and brush_ramp must be positive")
        if self.homing.current_threshold_ma > self.motor.output_current_ma:
            raise ConfigError(f"drives.homing.current_threshold_ma = {self.homing.current_threshold_ma} exceeds the output "
                              f"current limit drives.motor.output_current_ma = {self.motor.output_current_ma}: a "
                              "current-threshold homing would never see its threshold")
        if self.serial_numbers is not None and set(self.serial_numbers) != set(ids):
            raise ConfigError(f"drives.serial_numbers names nodes {sorted(self.serial_numbers)}; give one for each of "
                              f"the drives {ids}, or leave it out")

    def screw_force(self, current_ma: float | None = None) -> float:
        """N a screw pushes at the nut at ``current_ma`` (default: the output current limit 0x6410/2):
        I kt 2 pi gear / lead x efficiency."""
        current = self.motor.output_current_ma if current_ma is None else current_ma
        return current * 1e-3 * self.motor.torque_constant * 2 * math.pi * self.gear_ratio / self.lead * \
            self.screw_efficiency


@dataclasses.dataclass
class LoadCellBenchConfig:
    source: Literal["analog", "sensor_node"] = "analog"
    gain: tuple[float, float] = (0.0392, 0.0392)   # N per mV (analog source)
    tare: bool = True
    offset_mv: tuple[float, float] = (535.0, 480.0)  # bias used when tare is off (measured once)
    capacity: float = 196.0
    analog_range_mv: tuple[float, float] = (0.0, 5000.0)   # the EPOS2 70/10's analog inputs: 0..5 V


@dataclasses.dataclass
class SensorNodeConfig:
    dbc: str = "hardware/sensors.dbc"
    node_id: int = 16             # its frames go out as its TPDO1/TPDO2 (0x190, 0x290): no drive listens there
    ir_every: int = 1             # SYNCs between IR frames


@dataclasses.dataclass
class IrBenchConfig:
    k: tuple[float, float, float, float] = (0.2786,) * 4
    v0: tuple[float, float, float, float] = (0.10,) * 4
    valid_range: tuple[float, float] = (0.10, 0.80)


@dataclasses.dataclass
class LimitsConfig:
    """The bench's limits: the supervisor's (defaults: ``safety.SafetyConfig``'s) and the bus's."""

    force_factor: float = SafetyConfig.force_factor
    ir_obstacle: float = SafetyConfig.ir_obstacle
    stale_timeout: float = 0.02
    max_nut_speed: float = SafetyConfig.max_nut_speed
    max_error_frames: int = 5     # error frames within error_window -> communication fault
    error_window: float = 1.0     # s
    max_bus_load: float = 0.85    # worst-case share of the bus the cyclic traffic may take


@dataclasses.dataclass
class BenchConfig:
    interface: str = "virtual"
    channel: str = "ropeclean"
    bitrate: int = 1000000
    control_rate: float = 500.0
    pipelined: bool = True        # paced runs: each cycle takes the answers to the last SYNC, then sends the next
    drives: DriveConfig = dataclasses.field(default_factory=DriveConfig)
    load_cells: LoadCellBenchConfig = dataclasses.field(default_factory=LoadCellBenchConfig)
    sensor_node: SensorNodeConfig = dataclasses.field(default_factory=SensorNodeConfig)
    ir: IrBenchConfig = dataclasses.field(default_factory=IrBenchConfig)
    limits: LimitsConfig = dataclasses.field(default_factory=LimitsConfig)

    def __post_init__(self):
        if self.limits.ir_obstacle < self.ir.valid_range[0]:
            raise ConfigError(f"bench.limits.ir_obstacle = {self.limits.ir_obstacle} m lies below the IR sensors' "
                              f"valid range {list(self.ir.valid_range)}: an obstacle there reads as no reading")
        if self.sensor_node.node_id in (*self.drives.screw_nodes, self.drives.brush_node, self.drives.master_node_id):
            raise ConfigError(f"bench.sensor_node.node_id = {self.sensor_node.node_id} is already a drive's or the master's")
        if not 10.0 <= self.control_rate <= 2000.0:
            raise ConfigError(f"bench.control_rate must be in [10, 2000] Hz, got {self.control_rate}")
        force = self.drives.screw_force()
        if force > self.load_cells.capacity:
            fits = self.load_cells.capacity / self.drives.screw_force(1.0)
            raise ConfigError(
                f"drives.motor.output_current_ma = {self.drives.motor.output_current_ma} lets a screw push "
                f"{force:.0f} N at the nut (kt {self.drives.motor.torque_constant:g} N m/A, gear "
                f"{self.drives.gear_ratio:g}, lead {self.drives.lead:g} m), more than the load cells' "
                f"{self.load_cells.capacity:g} N: a switch or a wall the unit runs into would overload them; "
                f"at most {fits:.0f} mA fits")

    @property
    def period(self) -> float:
        return 1.0 / self.control_rate

    def resolve(self, path: str) -> Path:
        p = Path(path)
        return p if p.is_absolute() or p.exists() else REPO_DIR / p

    @staticmethod
    def load(path_or_text="hardware/bench.yaml") -> "BenchConfig":
        if isinstance(path_or_text, BenchConfig):
            return path_or_text
        if isinstance(path_or_text, str) and path_or_text.endswith((".yaml", ".yml")) and not Path(path_or_text).exists():
            path_or_text = str(REPO_DIR / path_or_text)
        return load_dataclass(BenchConfig, path_or_text, "bench")
