"""Impedance-controller gain sets (thesis Sec. 4.1, 5.2), converted once from N/mm to SI.

With x in metres, the target mass M, damping B and stiffness k0 of Eq. (4.3)-(4.5) scale by 1000
(M = 1 N s^2/mm = 1000 kg); kp, kd, ki and eta relate force to force and are unchanged.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from ..config import ConfigError, load_dataclass, yaml_problem
from .units import MM_PER_M


@dataclasses.dataclass(frozen=True)
class ImpedanceGains:
    """Target impedance and adaptation gains of Eq. (4.4)-(4.5), SI (kg, N s/m, N/m, -, s, 1/s, -)."""

    M: float = 1000.0
    B: float = 5.0e4
    k0: float = 1.0e5
    kp: float = 20.0
    kd: float = 0.01
    ki: float = 10.0
    eta: float = 10.0

    def __post_init__(self):
        for name in ("M", "B", "k0", "kp", "kd", "ki", "eta"):
            value = getattr(self, name)
            if not (value == value) or value < 0 or (name == "M" and value == 0):
                raise ConfigError(f"gains.{name} must be {'positive' if name == 'M' else 'non-negative'}, got {value}")

    @staticmethod
    def from_thesis_units(M, B, K, kp, kd, ki, eta) -> "ImpedanceGains":
        """From the thesis's N/mm units (M in N s^2/mm, B in N s/mm, K in N/mm)."""
        return ImpedanceGains(M * MM_PER_M, B * MM_PER_M, K * MM_PER_M, kp, kd, ki, eta)

    def in_thesis_units(self) -> dict:
        return {"M": self.M / MM_PER_M, "B": self.B / MM_PER_M, "K": self.k0 / MM_PER_M,
                "kp": self.kp, "kd": self.kd, "ki": self.ki, "eta": self.eta}

    @staticmethod
    def load(spec) -> "ImpedanceGains":
        """The one resolver of a gains argument: a preset name (``PRESETS``), a YAML file of gains
        (``from_file``), a mapping of SI gains, or an ImpedanceGains."""
        if isinstance(spec, ImpedanceGains):
            return spec
        if isinstance(spec, dict):
            return load_dataclass(ImpedanceGains, _with_base(dict(spec), "si", "controller.gains."), "controller.gains")
        if isinstance(spec, str) and spec in PRESETS:
            return PRESETS[spec]
        if isinstance(spec, str) and not spec.endswith((".yaml", ".yml")):
            raise ConfigError(f"unknown gain preset {spec!r}; presets are {sorted(PRESETS)} or give a YAML file")
        if not isinstance(spec, (str, Path)):
            raise ConfigError(f"controller.gains: a preset name {sorted(PRESETS)}, a YAML file or a mapping of "
                              f"gains, got {spec!r}")
        return ImpedanceGains.from_file(spec)

    @staticmethod
    def from_file(path) -> "ImpedanceGains":
        """A gain file gives every gain (SI, or the thesis's units with ``units: thesis``), or names a
        preset with ``base:`` and gives only the gains it changes (in the file's units).

        Thesis units use the thesis's names (M, B, K in N s^2/mm, N s/mm, N/mm)."""
        file = Path(path)
        if not file.is_file():
            raise ConfigError(f"gains: no such file {str(file)!r}")
        try:
            data = yaml.safe_load(file.read_text()) or {}
        except yaml.YAMLError as err:
            raise ConfigError(f"{file.name}: malformed YAML, {yaml_problem(err)}") from err
        if not isinstance(data, dict):
            raise ConfigError(f"{file.name}: expected a mapping of gains")
        units = data.pop("units", "si")
        names = ["M", "B", "K" if units == "thesis" else "k0", "kp", "kd", "ki", "eta"]
        if units not in ("si", "thesis"):
            raise ConfigError(f"{file.name}: units must be 'si' or 'thesis', got {units!r}")
        data = _with_base(data, units, f"{file.name}: ")
        missing = [n for n in names if n not in data]
        if missing:
            raise ConfigError(f"{file.name}: missing gain(s) {missing}; a gain file gives all of {names}, "
                              f"or names a preset with 'base:' and gives only what it changes")
        if units == "thesis":
            unknown = [k for k in data if k not in names]
            if unknown:
                raise ConfigError(f"{file.name}: unknown key(s) {unknown}; known keys are {names}")
            values = load_dataclass(ImpedanceGains, {("k0" if k == "K" else k): v for k, v in data.items()}, file.name)
            return ImpedanceGains.from_thesis_units(values.M, values.B, values.k0, values.kp, values.kd,
                                                    values.ki, values.eta)
        return load_dataclass(ImpedanceGains, data, file.name)


def _with_base(data: dict, units: str, where: str) -> dict:
    """Gains that name a preset (``base:``): the preset's values, in ``units`` ("si" or "thesis"),
    under the ones ``data`` gives; ``data`` as it is without one."""
    base = data.pop("base", None)
    if base is None:
        return data
    if base not in PRESETS:
        raise ConfigError(f"{where}base must be a preset, one of {sorted(PRESETS)}; got {base!r}")
    preset = PRESETS[base].in_thesis_units() if units == "thesis" else dataclasses.asdict(PRESETS[base])
    return {**preset, **data}


PRESETS = {
    # Ch. 5.2: M = 1, B = 50, K = 100, kp = 20, kd = 0.01, ki = 10, eta = 10
    "thesis-sim": ImpedanceGains.from_thesis_units(1, 50, 100, 20, 0.01, 10, 10),
    # Sec. 4.1.3, after root-locus tuning: kp = 6, kd = 0.06, ki = 20, eta = 6 (M, B, K as Ch. 5.2)
    "thesis-tuned": ImpedanceGains.from_thesis_units(1, 50, 100, 6, 0.06, 20, 6),
    # Sec. 4.1.3, the starting point of the tuning: ki = 5, kd = 0.01, kp = 5, eta = 5
    "thesis-initial": ImpedanceGains.from_thesis_units(1, 50, 100, 5, 0.01, 5, 5),
}
