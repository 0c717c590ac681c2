"""``BenchConfig``: the real (or emulated) bench, loaded from ``hardware/bench.yaml``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ..config import ConfigError, load_dataclass
from ..safety import SafetyConfig

REPO_DIR = Path(__file__).resolve().parent.parent.parent


@dataclasses.dataclass
class MotorConfig:
    """Motor data written to 0x6410 (the thesis names no motor: a maxon RE 40, 24 V, is assumed)."""
    continuous_current_ma: int = 5770
    output_current_ma: int = 11540
    pole_pairs: int = 1
    max_speed_rpm: int = 12000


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
    current_threshold_ma: int = 3000   # 0x2080
    offset: float = 0.0           # m moved off the switch after it is found (0x607C)
    position: float = 0.5531      # m: the nut position the drive then reads (0x2081)
    timeout: float = 6.0          # s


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
    motor: MotorConfig = dataclasses.field(default_factory=MotorConfig)
    identity: IdentityConfig = dataclasses.field(default_factory=IdentityConfig)
    homing: HomingConfig = dataclasses.field(default_factory=HomingConfig)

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
