"""``BenchConfig``: the real (or emulated) bench, loaded from ``hardware/bench.yaml``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ..config import ConfigError, load_dataclass

REPO_DIR = Path(__file__).resolve().parent.parent.parent


@dataclasses.dataclass
class DriveConfig:
    object_dictionary: str = "hardware/epos2_70_10.eds"
    screw_nodes: tuple[int, int] = (1, 2)
    brush_node: int = 3
    heartbeat_ms: int = 50
    heartbeat_timeout_factor: float = 3.0
    sdo_timeout: float = 0.3
    encoder_pulses: int = 500
    gear_ratio: float = 4.8
    lead: float = 0.01
    brush_gear_ratio: float = 10.0

    def __post_init__(self):
        ids = list(self.screw_nodes) + [self.brush_node]
        if len(set(ids)) != 3 or any(not 1 <= i <= 127 for i in ids):
            raise ConfigError(f"drives: node ids must be three distinct values in 1..127, got {ids}")
        if not (self.encoder_pulses > 0 and self.gear_ratio > 0 and self.lead > 0 and self.heartbeat_ms > 0):
            raise ConfigError("drives: encoder_pulses, gear_ratio, lead and heartbeat_ms must be positive")


@dataclasses.dataclass
class LoadCellBenchConfig:
    source: Literal["analog", "sensor_node"] = "analog"
    gain: tuple[float, float] = (0.0392, 0.0392)   # N per mV (analog source)
    tare: bool = True
    offset_mv: tuple[float, float] = (35.0, -20.0)  # bias used when tare is off (measured once)
    capacity: float = 196.0


@dataclasses.dataclass
class SensorNodeConfig:
    dbc: str = "hardware/sensors.dbc"


@dataclasses.dataclass
class IrBenchConfig:
    k: tuple[float, float, float, float] = (0.2786,) * 4
    v0: tuple[float, float, float, float] = (0.10,) * 4
    valid_range: tuple[float, float] = (0.10, 0.80)


@dataclasses.dataclass
class LimitsConfig:
    force_factor: float = 2.0
    ir_obstacle: float = 0.11
    stale_timeout: float = 0.02
    max_nut_speed: float = 0.1


@dataclasses.dataclass
class BenchConfig:
    interface: str = "virtual"
    channel: str = "ropeclean"
    bitrate: int = 1000000
    control_rate: float = 500.0
    drives: DriveConfig = dataclasses.field(default_factory=DriveConfig)
    load_cells: LoadCellBenchConfig = dataclasses.field(default_factory=LoadCellBenchConfig)
    sensor_node: SensorNodeConfig = dataclasses.field(default_factory=SensorNodeConfig)
    ir: IrBenchConfig = dataclasses.field(default_factory=IrBenchConfig)
    limits: LimitsConfig = dataclasses.field(default_factory=LimitsConfig)

    def __post_init__(self):
        if self.limits.ir_obstacle < self.ir.valid_range[0]:
            raise ConfigError(f"bench.limits.ir_obstacle = {self.limits.ir_obstacle} m lies below the IR sensors' "
                              f"valid range {list(self.ir.valid_range)}: an obstacle there reads as no reading")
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
