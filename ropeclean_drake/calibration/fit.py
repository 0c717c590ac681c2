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
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from ..config import ConfigError
from ..montecarlo.distributions import load_distributions
from .runs import GAIN_SCALED, gather_cells, run_cell, run_parameters
from .runs import component_under, run_cells  # noqa: F401 - importable from here, as before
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


GAIN_UNKNOWNS = tuple(Unknown(f"{g}_scale", 0.25, 4.0, 1.0, f"x the preset's {label}")
                      for g, label in zip(GAIN_SCALED, ("kp", "ki", "impedance damping B")))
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

    def __init__(self, client, unknowns, cells, plant, gains, fixed, share_bounds=None, bar=None, engine="batched"):
        self.client, self.unknowns, self.cells, self.plant, self.gains = client, unknowns, cells, plant, gains
        self.engine = engine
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
        results = gather_cells(self.client, calls, self.engine, bar=self.bar)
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
              share_bounds=None, bar=None, engine: str = "batched") -> dict:
    """Fit ``unknowns`` to ``cells`` (module docstring; ``share_bounds``: ``_Residuals``): {theta,
    cost (sum of squared residuals / 2), values {cell key: ours}, std (per unknown, in its fitted
    coordinate), pinned, at_bound, nfev}. ``bar``: a tqdm bar that counts the runs; ``engine``:
    ``runs.gather_cells``'s."""
    model = _Residuals(client, unknowns, cells, plant, gains, fixed or {}, share_bounds, bar, engine)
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
              joint: bool = False, brush_bound: bool = False, progress=print, bars: bool = False,
              engine: str = "batched") -> dict:
    """Fit the bench group (``bench_unknowns``) for each candidate of the bench's gains and the step's
    group, keep the gains with the lowest cost over Table 5.10; returns {gains, theta, groups
    (name: (fit, unknowns)), kept, costs}. ``brush_bound``: also hold each brush's share of the bench
    FTIC readings under ``cells.thesis_brush_share_bounds`` (which the thesis's FTIC+DOB STD cells
    set: those predictions are then bounded by the fit, not independent of it). ``bars``: a progress
    bar per group on stderr, moved by every run. The groups are fitted side by side (one thread
    each), their runs sharing the client's workers."""
    unknown = set(gains_candidates) - set(BENCH_GAINS)
    if unknown or not gains_candidates:
        raise ConfigError(f"calibrate: bench gains must be among {list(BENCH_GAINS)}, got {list(gains_candidates)}")
    fit = [c for c in cells if c.role == "fit"]
    bench = [c for c in fit if c.scenario.startswith("exp_") and c.mode == FIT_MODE]
    unknowns, bounds = bench_unknowns(joint), thesis_brush_share_bounds() if brush_bound else None
    step = [c for c in fit if c.scenario in SIM_STEPS]
    fits = {(gains, "bench"): dict(unknowns=unknowns, cells=bench, gains=gains, fixed=BENCH_FIXED, share_bounds=bounds)
            for gains in gains_candidates}
    fits["step"] = dict(unknowns=STEP_UNKNOWNS, cells=step)

    def run(name, spec):   # one group's fit, with its own bar
        label = f"{name[0]}, bench" if name != "step" else "step"
        with tqdm(desc=f"fit {label}", unit=" runs", file=sys.stderr, disable=not bars, leave=False) as runs:
            return fit_group(client, plant=plant, max_nfev=max_nfev, bar=runs, engine=engine, **spec)
    # the groups are independent: fitted side by side, so that their runs keep every worker busy
    with ThreadPoolExecutor(max_workers=len(fits)) as pool:
        futures = {name: pool.submit(run, name, spec) for name, spec in fits.items()}
        groups = {name: (futures[name].result(), spec["unknowns"]) for name, spec in fits.items()}
    costs = {gains: groups[(gains, "bench")][0]["cost"] for gains in gains_candidates}
    for name, (result, _) in groups.items():
        label = f"{name[0]:14s} bench" if name != "step" else f"{'step':14s}      "
        progress(f"  {label}    cost {result['cost']:.4f} ({result['nfev']} iterations)")
    best = min(costs, key=costs.get)
    kept = {k: v for k, v in groups.items() if k == "step" or k[0] == best}
    theta = dict(BENCH_FIXED)
    for result, _ in kept.values():
        theta.update(result["theta"])
    return {"gains": best, "theta": theta, "groups": groups, "kept": kept, "costs": costs}


def predict(client, cells, theta: dict, gains: str, plant: str = "linear", progress: bool = False,
            engine: str = "batched") -> dict:
    """{cell key: ours} of every cell with ``theta`` fixed and the bench's ``gains``."""
    runs = sorted({(c.scenario, c.mode) for c in cells})
    results = gather_cells(client, [(run_cell, s, m, plant, gains, run_parameters(s, theta)) for s, m in runs],
                           engine, progress=progress, desc="predict")
    return {(s, m, metric): r[metric] for (s, m), r in zip(runs, results) for metric in METRICS}


def brush_shares(client, theta: dict, gains: str, plant: str = "linear", scenarios=None,
                 progress: bool = False, engine: str = "batched") -> dict:
    """{bench sine: the share of its FTIC reading's variance that is the brush's} under ``theta``:
    1 - (STD without the brush / STD)^2, the same run made again with the brush's eccentricity 0.
    ``scenarios``: the bench sines to do (default all six)."""
    scenarios = list(scenarios or [s for pair in BENCH_SINES.values() for s in pair])
    calls = [(run_cell, s, FIT_MODE, plant, gains, {**run_parameters(s, theta), **extra})
             for s in scenarios for extra in ({}, WITHOUT_BRUSH)]
    r = gather_cells(client, calls, engine, progress=progress, desc="brush shares")
    return {s: _brush_share(r[2 * n]["std"], r[2 * n + 1]["std"]) for n, s in enumerate(scenarios)}
