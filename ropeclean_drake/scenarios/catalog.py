"""The thesis's scenarios (Ch. 5) as packaged YAML: ``Scenario``, ``list_scenarios``, ``load_scenario``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal, Optional

from ..config import ConfigError, load_dataclass
from ..model import thesis
from ..physics.disturbances import Disturbance, DisturbanceComponent

SCENARIO_DIR = Path(__file__).resolve().parent


@dataclasses.dataclass
class Scenario:
    name: str = ""
    title: str = ""
    source: str = ""
    kind: Literal["simulation", "experiment"] = "simulation"
    duration: float = 11.0
    window: Optional[tuple[float, float]] = None
    force_reference: float = thesis.FORCE_REFERENCE
    gains: str = "thesis-sim"
    brush: str = "none"
    brush_rpm: float = 0.0
    wall: list[DisturbanceComponent] = dataclasses.field(default_factory=list)
    thesis: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not self.duration > 0:
            raise ConfigError(f"scenario {self.name}: duration must be positive")
        if self.window is not None and not (0 <= self.window[0] < self.window[1] <= self.duration):
            raise ConfigError(f"scenario {self.name}: window {self.window} must lie inside [0, {self.duration}]")

    @property
    def disturbance(self) -> Disturbance:
        return Disturbance(components=list(self.wall))

    @property
    def metrics_window(self) -> tuple[float, float]:
        if self.window is not None:
            return tuple(self.window)
        starts = [c.start for c in self.wall] or [0.0]
        return (min(starts), self.duration)


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path) -> Scenario:
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if str(name_or_path) in list_scenarios():
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
    else:
        path = Path(name_or_path)
        if path.suffix in (".yaml", ".yml") and not path.is_file():
            raise FileNotFoundError(f"no such scenario file: {str(path)!r}")
        if path.suffix not in (".yaml", ".yml") or not path.is_file():
            raise ConfigError(f"unknown scenario {str(name_or_path)!r} (not a packaged name nor a YAML file); "
                              f"known: {', '.join(list_scenarios())}")
    scenario = load_dataclass(Scenario, path, f"scenario {path.stem}")
    if not scenario.name:
        scenario.name = path.stem
    _resolve_paths(scenario, path.resolve().parent)
    return scenario


def _resolve_paths(scenario: Scenario, base: Path):
    """Relative paths in a scenario file (``gains:`` files, ``log`` disturbances' ``file:``) are
    relative to that file, wherever the command runs; made absolute here, once, for every user."""
    if isinstance(scenario.gains, str) and scenario.gains.endswith((".yaml", ".yml")):
        gains = Path(scenario.gains)
        if not gains.is_absolute():
            scenario.gains = str(base / gains)
        if not Path(scenario.gains).is_file():
            raise ConfigError(f"scenario {scenario.name}: gains file {str(gains)!r} not found next to the scenario "
                              f"({base})")
    for component in scenario.wall:
        if component.kind == "log" and component.file and not Path(component.file).is_absolute():
            component.file = str(base / component.file)
