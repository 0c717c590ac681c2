"""Packaged controller designs (``robust.yaml``: ``ropeclean tune``'s result) and the one resolver
of a ``--gains`` argument into ``run_scenario``'s ``controller_overrides``.

A controller YAML holds ``gains`` (a mapping of M, B, k0, kp, kd, ki, eta in SI, or a preset
name), and optionally ``dob`` and ``smc`` settings: the keys of ``ControllerConfig``.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from ...config import ConfigError, yaml_problem
from ...model.gains import PRESETS

DESIGN_DIR = Path(__file__).resolve().parent


def controller_designs() -> list[str]:
    return sorted(p.stem for p in DESIGN_DIR.glob("*.yaml"))


def controller_design_path(spec) -> Path:
    """The YAML file of a packaged controller design (``robust``), or ``spec`` as a path."""
    return DESIGN_DIR / f"{spec}.yaml" if spec in controller_designs() else Path(spec)


def controller_overrides(spec) -> dict:
    """``controller_overrides`` for a gain preset (``thesis-tuned``), a packaged controller design
    (``robust``), a controller YAML (with a ``gains`` key) or a gains YAML."""

    if spec is None:
        return {}
    if isinstance(spec, dict):
        return dict(spec)
    if spec in PRESETS:
        return {"gains": spec}
    path = controller_design_path(spec)
    if path.suffix in (".yaml", ".yml") and not path.is_file():
        raise ConfigError(f"gains: no such file {str(path)!r}")
    if path.suffix not in (".yaml", ".yml"):
        raise ConfigError(f"unknown gains {spec!r}: a gain preset {sorted(PRESETS)}, a controller design "
                          f"{controller_designs()} or a YAML file")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{path.name}: malformed YAML, {yaml_problem(err)}") from err
    if isinstance(data, dict) and "gains" in data:
        return data
    return {"gains": str(path)}
