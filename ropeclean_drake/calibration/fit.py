"""Calibration of the bench's physical unknowns to the thesis's FTIC cells.

The unknowns (``all_unknowns()``, also ``UNKNOWNS``, read when asked for; each bounded to a physical
range docs/calibration.md justifies):

- of the test bench: the amplitude of its sines as a scale of the stated 30 mm (``WALL_SCALE``: the
  thesis's "magnitude" may be peak to peak, and the bench's mount is compliant; its own bench FTIC
  is 2.5 x better than its simulated FTIC at the same stated disturbance, Tables 5.4 and 5.10);
- per brush (general, spiral, V): the contact stiffness ke (a scale of the identified 2.29 N/mm,
  Sec. 4.2.1.1), the brush's eccentricity (a scale of its amplitude, ``brush.BRUSH_PRESETS_M``) and
  the white noise the load cells read on top of the contact force while it turns (the bench's cells
  are readings, and a noise widens a max-min much more than it raises an STD; bounded above by
  ``noise_bound``); be and the side phase nominal (``BENCH_FIXED``);
- the simulated step's rise time, contact damping and metrics window (Tables 5.2 and 5.6; the
  thesis states none of them);
- which gains the bench ran: a choice among ``BENCH_GAINS``, each fitted, the best kept; with
  ``joint``, also scales of that preset's kp, ki and B (one controller for every brush).

Two groups are fitted, each to its own cells: the bench's (``bench_unknowns``) to all of Table
5.10's FTIC cells, the step's to the two simulated steps' FTIC cells, by
``scipy.optimize.least_squares`` (trust region with bounds) on the residuals log(ours / thesis),
over log-scaled unknowns. The Jacobian is by forward differences, its columns run in parallel on
the Dask client.

Uncertainty: cov = s^2 (J^T J)^+ at the solution, s = ``CELL_UNCERTAINTY`` (the relative
uncertainty assumed for a thesis cell: one run each, no repeat given) or the residuals' own scatter
where there are more cells than unknowns and it is larger. An unknown is *pinned* when its 1-sigma
interval spans less than a quarter of its range (in log for the scales).
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from ..analysis.metrics import force_metrics
from ..config import ConfigError
from ..montecarlo.distributions import load_distributions
from ..montecarlo.tasks import contact_overrides, gather
from ..control.smc import SmcConfig
from ..model.gains import ImpedanceGains
from ..physics.brush import BRUSH_PRESETS_M
from ..scenarios import load_scenario, run_scenario
from .cells import (
    BENCH_SINES,
    FIT_MODE,
    METRICS,
    SIM_STEPS,
    table_cells,
    thesis_brush_share_bounds,
)

BENCH_GAINS = ("thesis-tuned", "thesis-sim", "thesis-initial")
CELL_UNCERTAINTY = 0.10
FD_STEP = 0.05   # forward-difference step in the fitted coordinates (5 % for a scale)


@dataclasses.dataclass(frozen=True)
class Unknown:
    name: str
    low: float
    high: float
    start: float
    unit: str
    log: bool = True   # fitted in log (a positive scale) or linearly (a phase)


NOISE_LOW = 0.05          # N, the station's nominal load-cell noise (``sensors.LoadCellConfig``)
NOISE_RANGE_SIGMAS = 7.8  # the expected range of 2 x 10^4 standard-normal samples (two cells, 10 s at 1 kHz)


def noise_bound(brush: str) -> float:
    """The largest load-cell noise (N, white, per sample) the thesis's readings with ``brush`` allow: the
    smallest max-min of that brush's rows of Table 5.10, in any mode, over ``NOISE_RANGE_SIGMAS`` (a noise
    spans at least that much of the reading whatever the controller does)."""
    return min(c.thesis for c in table_cells() if c.scenario in BENCH_SINES[brush] and c.metric == "max_min") \
        / NOISE_RANGE_SIGMAS


BENCH_WALL = "glass"   # the test bench's wall (Fig. 5.13)


def ke_band(brush: str) -> tuple:
    """The contact stiffness band (x 2.29 N/mm) of ``brush`` on the bench's glass: the Monte-Carlo's
    (``montecarlo/default.yaml``, the project's one statement of it; docs/montecarlo.md)."""
    return tuple(load_distributions().contact[BENCH_WALL][brush].ke_scale)


def brush_unknowns(brush: str) -> tuple:
    """(ke, amplitude, noise) of ``brush``: its contact stiffness (within ``ke_band``), its eccentricity,
    and what the load cells read on top of the contact force while it turns. Its contact damping and
    side phase stay nominal (``BENCH_FIXED``): fitted per brush (an earlier model), the data pinned
    neither."""
    low, high = ke_band(brush)
    return (Unknown(f"ke_{brush}", low, high, min(max(1.0, low), high), "x 2.29 N/mm"),
            Unknown(f"amplitude_{brush}", 0.05, 3.0, 1.0, "x the brush's eccentricity"),
            Unknown(f"noise_{brush}", NOISE_LOW, noise_bound(brush), 0.1, "N, load-cell reading noise"))


GAIN_UNKNOWNS = (Unknown("kp_scale", 0.25, 4.0, 1.0, "x the preset's kp"),
                 Unknown("ki_scale", 0.25, 4.0, 1.0, "x the preset's ki"),
                 Unknown("B_scale", 0.25, 4.0, 1.0, "x the preset's impedance damping B"))
GAIN_SCALED = tuple(u.name.removesuffix("_scale") for u in GAIN_UNKNOWNS)   # kp, ki, B
WALL_SCALE = Unknown("wall_scale", 0.25, 1.0, 0.5, "x the stated 30 mm amplitude of the bench's sines")


def bench_unknowns(joint: bool = False) -> tuple:
    """The bench group, fitted to all of Table 5.10's FTIC cells at once: the sines' wall scale (one
    test bench), each brush's ``brush_unknowns``, and with ``joint`` the scales of the bench preset's
    kp, ki and B (one controller for every brush; B sets the impedance's corner k0 / B, 0.32 Hz for
    the thesis's gains, inside the bench's band)."""
    return (GAIN_UNKNOWNS if joint else ()) + (WALL_SCALE,) + tuple(u for b in BENCH_SINES for u in brush_unknowns(b))


BENCH_FIXED = {f"{k}_{b}": v for b in BENCH_SINES for k, v in (("be", 1.0), ("phase", 0.5 * math.pi))}
STEP_UNKNOWNS = (Unknown("rise_time", 0.005, 0.5, 0.02, "s"),
                 Unknown("be_step", 0.1, 2.0, 1.0, "x 0.062 N s/mm"),
                 Unknown("window", 0.5, 10.0, 2.0, "s of the metrics window from the step's start"))


def all_unknowns() -> tuple:
    """Every unknown a calibration can fit: the bench group with ``joint``, then the step's."""
    return bench_unknowns(joint=True) + STEP_UNKNOWNS


def __getattr__(name):   # UNKNOWNS on demand: the ke bands come from the Monte-Carlo's YAML
    if name == "UNKNOWNS":
        return all_unknowns()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def run_parameters(scenario: str, theta: dict) -> dict:
    """The run parameters (ke, be, amplitude, phase, noise, wall_scale, rise_time, window) of
    ``scenario`` under ``theta``: a bench scenario takes its brush's contact, eccentricity and noise,
    the wall scale if it has an offset sine, and the step's rise time and window if it has a step; a
    simulated step the step's; what ``theta`` does not give stays nominal."""
    sc = load_scenario(scenario)
    out = {}
    if sc.kind == "experiment":
        for key in ("ke", "be", "amplitude", "phase", "noise"):
            if f"{key}_{sc.brush}" in theta:
                out[key] = theta[f"{key}_{sc.brush}"]
        out.update({f"{g}_scale": theta[f"{g}_scale"] for g in GAIN_SCALED if f"{g}_scale" in theta})
        if "wall_scale" in theta and any(c.kind == "sine" and c.channel == "offset" for c in sc.wall):
            out["wall_scale"] = theta["wall_scale"]
    elif "be_step" in theta and any(c.kind == "step" for c in sc.wall):
        out["be"] = theta["be_step"]
    for key in ("rise_time", "window"):
        if key in theta and any(c.kind == "step" for c in sc.wall):
            out[key] = theta[key]
    return out


def run_cell(scenario: str, mode: str, plant: str, gains, params: dict) -> dict:
    """One Dask task: ``scenario`` in ``mode`` with the run parameters ``params`` (and the bench's
    ``gains`` when given, on a bench scenario); {metric: value} of ``METRICS``, NaN if it raised.
    ``params`` may also hold, for ``examples/calibration_sensitivity.py`` (no fitted cell sees them):
    ``smc_slope_scale``, the SMC's boundary-layer slope as a scale of ``SmcConfig``'s, and
    ``disturbance_scale``, a scale of every wall component's amplitude.

    A bench scenario's metrics are of the load cells' readings (what the thesis's bench recorded),
    a simulation's of the true contact force; ``window`` (s) ends the metrics window that long after
    its start (the step's)."""
    sc = load_scenario(scenario)
    changes = {"gains": gains} if gains and sc.kind == "experiment" else {}
    if "rise_time" in params or "wall_scale" in params or "disturbance_scale" in params:
        changes["wall"] = [component_under(c, params) for c in sc.wall]
    if "window" in params:
        start = sc.metrics_window[0]
        changes["window"] = (start, min(start + params["window"], sc.duration))
    sc = dataclasses.replace(sc, **changes)
    controller = {}
    scaled = {g: params[f"{g}_scale"] for g in GAIN_SCALED if f"{g}_scale" in params}
    if scaled:   # the preset's gains with some scaled
        base = ImpedanceGains.load(sc.gains)
        controller = {"gains": dataclasses.replace(base, **{g: getattr(base, g) * v for g, v in scaled.items()}),
                      "allow_unstable_gains": True}
    if "smc_slope_scale" in params and "smc" in mode:   # the SMC's layer slope Ks c / phi scaled (phi / scale)
        controller["smc"] = {"boundary_layer": SmcConfig().boundary_layer / params["smc_slope_scale"]}
    station = contact_overrides(plant, params.get("ke", 1.0), params.get("be", 1.0))
    if sc.brush != "none":
        station["brush"] = {"preset": sc.brush, "amplitude": params.get("amplitude", 1.0) * BRUSH_PRESETS_M[sc.brush],
                            "side_phase": (0.0, params.get("phase", 0.0))}
    if "noise" in params:
        station["load_cell"] = {"noise_std": params["noise"]}
    try:
        result = run_scenario(sc, mode, plant, controller_overrides=controller or None, station_overrides=station)
        metrics = result.metrics if sc.kind != "experiment" else \
            force_metrics(result.t, result.force_measured, sc.force_reference, sc.metrics_window)
    except Exception:   # noqa: BLE001 - a point of the search that breaks the run scores NaN (inf cost)
        return {m: math.nan for m in METRICS}
    return {m: float(metrics[m]) for m in METRICS}


def component_under(c, params: dict):
    """A wall component with the run's ``rise_time`` (a step) or ``wall_scale`` (an offset sine), and
    its amplitude times ``disturbance_scale`` (any component) if given."""
    if c.kind == "step" and "rise_time" in params:
        c = dataclasses.replace(c, rise_time=params["rise_time"])
    if c.kind == "sine" and c.channel == "offset" and "wall_scale" in params:
        c = dataclasses.replace(c, amplitude=c.amplitude * params["wall_scale"])
    if "disturbance_scale" in params:
        c = dataclasses.replace(c, amplitude=c.amplitude * params["disturbance_scale"])
    return c


def _to_x(unknowns, theta: dict) -> np.ndarray:
    return np.array([math.log(theta[u.name]) if u.log else theta[u.name] for u in unknowns])


def _to_theta(unknowns, x) -> dict:
    return {u.name: float(math.exp(v) if u.log else v) for u, v in zip(unknowns, x)}


def _bounds(unknowns):
    lo = np.array([math.log(u.low) if u.log else u.low for u in unknowns])
    hi = np.array([math.log(u.high) if u.log else u.high for u in unknowns])
    return lo, hi


NO_BRUSH = "/no-brush"   # a run's mode with this suffix: the same run with the brush's eccentricity 0
WITHOUT_BRUSH = {"amplitude": 0.0}
SHARE_SCALE = 0.1        # a brush share 10 points over its bound weighs as a cell e (2.7 x) off


def _brush_share(std: float, std_without_brush: float) -> float:
    """The brush's share of a reading's variance: 1 - (STD without the brush / STD)^2."""
    return 1.0 - (std_without_brush / std) ** 2


class _Residuals:
    """log(ours / thesis) of ``cells`` at points x, each run once (cached), points in parallel; with
    ``share_bounds`` {bench sine: bound}, also max(0, brush share - bound) / ``SHARE_SCALE`` for each
    (the share from the same FTIC run made again without the brush)."""

    def __init__(self, client, unknowns, cells, plant, gains, fixed, share_bounds=None, bar=None):
        self.client, self.unknowns, self.cells, self.plant, self.gains = client, unknowns, cells, plant, gains
        self.bar = bar      # a tqdm bar each finished run moves (None: no progress shown)
        self.fixed, self.share_bounds = dict(fixed), dict(share_bounds or {})
        self.runs = sorted({(c.scenario, c.mode) for c in cells}) + [(s, FIT_MODE + NO_BRUSH) for s in self.share_bounds]
        self.cache = {}

    def values(self, x) -> dict:
        return self.cache[tuple(np.round(x, 12))]

    def evaluate(self, points) -> list:
        keys = [tuple(np.round(x, 12)) for x in points]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        calls = []
        for k in todo:
            theta = {**self.fixed, **_to_theta(self.unknowns, k)}
            calls += [(run_cell, s, m.removesuffix(NO_BRUSH), self.plant, self.gains,
                       {**run_parameters(s, theta), **(WITHOUT_BRUSH if m.endswith(NO_BRUSH) else {})})
                      for s, m in self.runs]
        results = gather(self.client, calls, bar=self.bar)
        for n, k in enumerate(todo):
            mine = results[n * len(self.runs):(n + 1) * len(self.runs)]
            self.cache[k] = {(s, m, metric): r[metric] for (s, m), r in zip(self.runs, mine) for metric in METRICS}
        return [self._residual(self.cache[k]) for k in keys]

    def _residual(self, values) -> np.ndarray:
        r = [math.log(values[c.key] / c.thesis) if values[c.key] > 0 else math.nan for c in self.cells]
        for s, bound in self.share_bounds.items():
            share = _brush_share(values[(s, FIT_MODE, "std")], values[(s, FIT_MODE + NO_BRUSH, "std")])
            r.append(max(0.0, share - bound) / SHARE_SCALE)
        r = np.array(r)
        return np.where(np.isfinite(r), r, 10.0)   # a run that broke: far from every cell

    def jacobian(self, x, lo, hi) -> np.ndarray:
        steps = [FD_STEP if x[j] + FD_STEP <= hi[j] else -FD_STEP for j in range(len(x))]
        points = [x] + [x + np.eye(len(x))[j] * steps[j] for j in range(len(x))]
        r = self.evaluate(points)
        return np.column_stack([(r[j + 1] - r[0]) / steps[j] for j in range(len(x))])


def fit_group(client, unknowns, cells, plant: str, gains=None, fixed=None, max_nfev: int = 30,
              share_bounds=None, bar=None) -> dict:
    """Fit ``unknowns`` to ``cells`` (module docstring; ``share_bounds``: ``_Residuals``): {theta,
    cost (sum of squared residuals / 2), values {cell key: ours}, std (per unknown, in its fitted
    coordinate), pinned, at_bound, nfev}. ``bar``: a tqdm bar that counts the runs."""
    model = _Residuals(client, unknowns, cells, plant, gains, fixed or {}, share_bounds, bar)
    lo, hi = _bounds(unknowns)
    x0 = np.clip(_to_x(unknowns, {u.name: u.start for u in unknowns}), lo, hi)
    res = least_squares(lambda x: model.evaluate([x])[0], x0, jac=lambda x: model.jacobian(x, lo, hi),
                        bounds=(lo, hi), method="trf", x_scale=hi - lo, max_nfev=max_nfev)
    J = model.jacobian(res.x, lo, hi)
    r = model.evaluate([res.x])[0]
    m, n = len(r), len(unknowns)
    s2 = CELL_UNCERTAINTY ** 2 if m <= n else max(CELL_UNCERTAINTY ** 2, float(r @ r) / (m - n))
    cov = s2 * np.linalg.pinv(J.T @ J)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return {"theta": _to_theta(unknowns, res.x), "cost": float(0.5 * r @ r), "values": model.values(res.x),
            "std": {u.name: float(s) for u, s in zip(unknowns, std)},
            "pinned": {u.name: bool(2 * s < 0.25 * (h - l)) for u, s, l, h in zip(unknowns, std, lo, hi)},
            "at_bound": {u.name: bool(min(v - l, h - v) < 1e-3 * (h - l)) for u, v, l, h in zip(unknowns, res.x, lo, hi)},
            "nfev": int(res.nfev)}


def calibrate(client, cells, plant: str = "linear", gains_candidates=BENCH_GAINS, max_nfev: int = 30,
              joint: bool = False, brush_bound: bool = False, progress=print, bars: bool = False) -> dict:
    """Fit the bench group (``bench_unknowns``) for each candidate of the bench's gains and the step's
    group, keep the gains with the lowest cost over Table 5.10; returns {gains, theta, groups
    (name: (fit, unknowns)), kept, costs}. ``brush_bound``: also hold each brush's share of the bench
    FTIC readings under ``cells.thesis_brush_share_bounds`` (which the thesis's FTIC+DOB STD cells
    set: those predictions are then bounded by the fit, not independent of it). ``bars``: a progress
    bar per group on stderr, moved by every run."""
    unknown = set(gains_candidates) - set(BENCH_GAINS)
    if unknown or not gains_candidates:
        raise ConfigError(f"calibrate: bench gains must be among {list(BENCH_GAINS)}, got {list(gains_candidates)}")
    fit = [c for c in cells if c.role == "fit"]
    bench = [c for c in fit if c.scenario.startswith("exp_") and c.mode == FIT_MODE]
    groups, costs = {}, {}
    unknowns, bounds = bench_unknowns(joint), thesis_brush_share_bounds() if brush_bound else None
    def bar(label):
        return tqdm(desc=f"fit {label}", unit=" runs", file=sys.stderr, disable=not bars, leave=False)
    for gains in gains_candidates:
        with bar(f"{gains}, bench") as runs:
            result = fit_group(client, unknowns, bench, plant, gains, fixed=BENCH_FIXED, max_nfev=max_nfev,
                               share_bounds=bounds, bar=runs)
        groups[(gains, "bench")] = (result, unknowns)
        costs[gains] = result["cost"]
        progress(f"  {gains:14s} bench    cost {result['cost']:.4f} ({result['nfev']} iterations)")
    best = min(costs, key=costs.get)
    step = [c for c in fit if c.scenario in SIM_STEPS]
    with bar("step") as runs:
        groups["step"] = (fit_group(client, STEP_UNKNOWNS, step, plant, max_nfev=max_nfev, bar=runs), STEP_UNKNOWNS)
    progress(f"  step           cost {groups['step'][0]['cost']:.4f} ({groups['step'][0]['nfev']} iterations)")
    kept = {k: v for k, v in groups.items() if k == "step" or k[0] == best}
    theta = dict(BENCH_FIXED)
    for result, _ in kept.values():
        theta.update(result["theta"])
    return {"gains": best, "theta": theta, "groups": groups, "kept": kept, "costs": costs}


def predict(client, cells, theta: dict, gains: str, plant: str = "linear", progress: bool = False) -> dict:
    """{cell key: ours} of every cell with ``theta`` fixed and the bench's ``gains``."""
    runs = sorted({(c.scenario, c.mode) for c in cells})
    results = gather(client, [(run_cell, s, m, plant, gains, run_parameters(s, theta)) for s, m in runs],
                     progress=progress, desc="predict")
    return {(s, m, metric): r[metric] for (s, m), r in zip(runs, results) for metric in METRICS}


def brush_shares(client, theta: dict, gains: str, plant: str = "linear", scenarios=None,
                 progress: bool = False) -> dict:
    """{bench sine: the share of its FTIC reading's variance that is the brush's} under ``theta``:
    1 - (STD without the brush / STD)^2, the same run made again with the brush's eccentricity 0.
    ``scenarios``: the bench sines to do (default all six)."""
    scenarios = list(scenarios or [s for pair in BENCH_SINES.values() for s in pair])
    calls = [(run_cell, s, FIT_MODE, plant, gains, {**run_parameters(s, theta), **extra})
             for s in scenarios for extra in ({}, WITHOUT_BRUSH)]
    r = gather(client, calls, progress=progress, desc="brush shares")
    return {s: _brush_share(r[2 * n]["std"], r[2 * n + 1]["std"]) for n, s in enumerate(scenarios)}
