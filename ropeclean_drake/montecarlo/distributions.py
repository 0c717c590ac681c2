"""What varies over a facade, as distributions a Monte-Carlo run draws from, reproducibly by seed.

Every range is a YAML mapping (``default.yaml`` is packaged and commented; ``climbing.yaml``
replaces each scenario's wall by one drawn from the climbing log's spectrum). What is drawn:

- the identified plant band of Eq. (4.23): a0 +-2 % per side (uniform); b1 = be a0 is the contact
  damping, drawn with the contact;
- the contact per wall material x brush: ke and be as scales of the identified 2.29 N/mm and
  0.062 N s/mm (log-uniform); be within b1's band of +-100 %;
- the brush: its eccentricity (a scale of the brush's amplitude, uniform), its phase per side
  (uniform over a turn) and its speed (uniform over ``BRUSH_RPM_RANGE``), in brushed scenarios;
- the load-cell noise (standard deviation, log-uniform) and its realisation (``noise_seed``);
- the stroke position at the start (x1, uniform);
- with ``wall.source: spectrum``: a multisine of ``lines`` frequencies drawn from the climbing
  log's amplitude spectrum (weights |X(f)|^2, f <= ``f_max_hz``), random phases, amplitudes in the
  spectrum's proportions, scaled to a peak-to-peak drawn within the unit's 100 mm adjusting range.

``draw(distributions, seed, index)`` uses its own generator, ``numpy.random.default_rng([seed,
index])``, so a draw depends only on (seed, index), never on which worker runs it or when.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from ..analysis.spectrum import amplitude_spectrum
from ..config import ConfigError, load_dataclass, load_typed, yaml_problem
from ..model import thesis
from ..physics.disturbances import load_distance_log
from ..scenarios.catalog import SCENARIO_DIR

PACKAGED = Path(__file__).resolve().parent


def _check_range(value, name: str, low: float = -math.inf, high: float = math.inf):
    lo, hi = value
    if not (low <= lo <= hi <= high):
        raise ConfigError(f"distributions.{name}: need {low:g} <= low <= high <= {high:g}, got [{lo:g}, {hi:g}]")


@dataclasses.dataclass
class ContactRange:
    """ke and be of one wall material and brush, as scales of the identified 2.29 N/mm and
    0.062 N s/mm (log-uniform within [low, high])."""

    ke_scale: tuple[float, float] = (0.8, 1.25)
    be_scale: tuple[float, float] = (0.1, 2.0)

    def check(self, name: str):
        """Positive ranges, be within b1's band of (4.23) (checked by ``Distributions``, which knows the name)."""
        _check_range(self.ke_scale, f"{name}.ke_scale", low=1e-3)
        _check_range(self.be_scale, f"{name}.be_scale", low=1e-3, high=1.0 + thesis.PN_BAND["b1"])


@dataclasses.dataclass
class WallDraw:
    """The wall: the scenario's own (``scenario``) or a multisine from a log's spectrum (``spectrum``)."""

    source: Literal["scenario", "spectrum"] = "scenario"
    log: str = "climbing_9m_min.csv"       # packaged scenario data, or a CSV path (time, distance)
    lines: int = 5
    f_max_hz: float = 2.0
    peak_to_peak_mm: tuple[float, float] = (10.0, thesis.WALL_DISTURBANCE_MAX_MM)

    def __post_init__(self):
        if not 1 <= self.lines <= 50:
            raise ConfigError(f"distributions.wall.lines: need 1 to 50 spectral lines, got {self.lines}")
        if not self.f_max_hz > 0:
            raise ConfigError(f"distributions.wall.f_max_hz must be positive, got {self.f_max_hz}")
        _check_range(self.peak_to_peak_mm, "wall.peak_to_peak_mm", low=0.0, high=thesis.WALL_DISTURBANCE_MAX_MM)


def _packaged(name: str = "default") -> dict:
    return yaml.safe_load((PACKAGED / f"{name}.yaml").read_text()) or {}


def _default_contact() -> dict:
    """The contact table of ``default.yaml`` (its one source)."""
    return load_typed(_packaged()["contact"], dict[str, dict[str, ContactRange]], "distributions.contact")


@dataclasses.dataclass
class Distributions:
    """The distributions of a Monte-Carlo run (see the module docstring and ``default.yaml``)."""

    a0_scale: tuple[float, float] = (1.0 - thesis.PN_BAND["a0"], 1.0 + thesis.PN_BAND["a0"])
    contact: dict[str, dict[str, ContactRange]] = dataclasses.field(default_factory=_default_contact)
    brush_amplitude_scale: tuple[float, float] = (0.5, 1.5)
    brush_rpm: tuple[float, float] = thesis.BRUSH_RPM_RANGE
    load_cell_noise_std: tuple[float, float] = (0.02, 0.2)
    stroke_x1: tuple[float, float] = (0.26, 0.29)
    wall: WallDraw = dataclasses.field(default_factory=WallDraw)

    def __post_init__(self):
        band = thesis.PN_BAND["a0"]
        _check_range(self.a0_scale, "a0_scale", 1.0 - band - 1e-12, 1.0 + band + 1e-12)
        _check_range(self.brush_amplitude_scale, "brush_amplitude_scale", low=0.0)
        _check_range(self.brush_rpm, "brush_rpm", low=0.0)
        _check_range(self.load_cell_noise_std, "load_cell_noise_std", low=1e-6)
        _check_range(self.stroke_x1, "stroke_x1", low=0.20, high=0.35)
        if not self.contact or not all(self.contact.values()):
            raise ConfigError("distributions.contact: need at least one wall material, each with at least one brush")
        for material, brushes in self.contact.items():
            for brush, contact in brushes.items():
                contact.check(f"contact.{material}.{brush}")

    @property
    def materials(self) -> list[str]:
        return sorted(self.contact)


def load_distributions(name_or_path="default") -> Distributions:
    """A packaged set (``default``, ``climbing``), a YAML file or text, a mapping, or a
    ``Distributions``. Keys it leaves out are those of ``default.yaml``; a key it gives replaces
    that key whole (a ``contact`` table replaces the whole table)."""

    if isinstance(name_or_path, Distributions):
        return name_or_path
    label = "distributions"
    data = name_or_path
    if isinstance(data, str) and "\n" not in data and (PACKAGED / f"{data}.yaml").is_file():
        label, data = f"distributions {data}", _packaged(data)
    elif isinstance(data, (str, Path)) and "\n" not in str(data):
        path = Path(data)
        if path.suffix not in (".yaml", ".yml") or not path.is_file():
            packaged = sorted(p.stem for p in PACKAGED.glob("*.yaml"))
            raise ConfigError(f"unknown distributions {str(data)!r}: a YAML file or one of {packaged}")
        label, data = path.name, path.read_text()
    if isinstance(data, str):
        try:
            data = yaml.safe_load(data)
        except yaml.YAMLError as err:
            raise ConfigError(f"{label}: malformed YAML, {yaml_problem(err)}") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: expected a mapping of distributions, got {data!r}")
    return load_dataclass(Distributions, {**_packaged(), **data}, label)


@functools.lru_cache(maxsize=4)
def _spectrum_lines(log: str, f_max_hz: float):
    """(frequencies Hz, amplitudes m) of the log's spectrum in (0, f_max_hz]."""
    path = Path(log) if Path(log).is_file() else SCENARIO_DIR / log
    if not path.is_file():
        raise ConfigError(f"distributions.wall.log: no such file {log!r} (nor among the packaged scenario data)")
    t, x = load_distance_log(path)
    spectrum = amplitude_spectrum(t, x)
    keep = (spectrum.freqs_hz > 0) & (spectrum.freqs_hz <= f_max_hz)
    if not keep.any():
        raise ConfigError(f"distributions.wall: the log {log!r} has no spectral line in (0, {f_max_hz}] Hz")
    return spectrum.freqs_hz[keep], spectrum.amplitude[keep]


def _log_uniform(rng, bounds) -> float:
    lo, hi = bounds
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def draw(distributions: Distributions, seed: int, index: int, brush: str | None = None) -> dict:
    """Draw ``index`` of the run seeded by ``seed``: a flat mapping of every drawn parameter (the CSV's
    columns). ``brush``: the scenario's brush when it names one (then only the material is drawn
    for the contact); otherwise the brush is drawn from the material's table."""
    d = distributions
    rng = np.random.default_rng([int(seed), int(index)])
    material = d.materials[int(rng.integers(len(d.materials)))]
    brushes = sorted(d.contact[material])
    drawn_brush = brushes[int(rng.integers(len(brushes)))]   # always drawn: the same stream either way
    if brush is None or brush == "none":
        brush = drawn_brush
    elif brush not in d.contact[material]:
        raise ConfigError(f"distributions.contact.{material}: no range for the scenario's brush {brush!r}; "
                          f"it has {brushes}")
    contact = d.contact[material][brush]
    out = {"seed": int(seed), "index": int(index), "material": material, "brush": brush,
           "a0_scale_left": float(rng.uniform(*d.a0_scale)), "a0_scale_right": float(rng.uniform(*d.a0_scale)),
           "ke_scale": _log_uniform(rng, contact.ke_scale), "be_scale": _log_uniform(rng, contact.be_scale),
           "brush_amplitude_scale": float(rng.uniform(*d.brush_amplitude_scale)),
           "brush_phase_left": float(rng.uniform(0, 2 * math.pi)),
           "brush_phase_right": float(rng.uniform(0, 2 * math.pi)),
           "brush_rpm": float(rng.uniform(*d.brush_rpm)),
           "load_cell_noise_std": _log_uniform(rng, d.load_cell_noise_std),
           "stroke_x1": float(rng.uniform(*d.stroke_x1)),
           "noise_seed": int(rng.integers(2 ** 31))}
    if d.wall.source == "spectrum":
        freqs, amps = _spectrum_lines(d.wall.log, d.wall.f_max_hz)
        weights = amps ** 2 / np.sum(amps ** 2)
        picked = np.sort(rng.choice(freqs.size, size=min(d.wall.lines, freqs.size), replace=False, p=weights))
        out["wall_peak_to_peak_mm"] = float(rng.uniform(*d.wall.peak_to_peak_mm))
        for k, i in enumerate(picked):
            out[f"wall_f{k + 1}_hz"] = float(freqs[i])
            out[f"wall_a{k + 1}"] = float(amps[i])   # relative; scaled to the peak-to-peak when applied
            out[f"wall_phase{k + 1}"] = float(rng.uniform(0, 2 * math.pi))
    return out
