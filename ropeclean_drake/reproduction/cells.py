"""Each cell of Tables 5.2-5.4 and 5.6-5.8 under the thesis's model, the reading that fits each table
best, the range its set-up can reach, and a verdict.

- ``thesis_model``: the literal reading (``readings.LITERAL``) on the thesis's model;
- ``best``: the one reading per table (the same for its three modes and two metrics) that minimises
  the sum of squared log ratios to the printed values over the table's six cells;
- ``physical``: the multibody station with this project's SMC and certified cut-off, as ``compare``
  runs it;
- ``bound_lo``/``bound_hi``: what the stated set-up can reach. FTIC and FTIC+DOB cells: the linear
  loop of the thesis's model (``analysis.cell_bounds.plant_input_loop``) over the plant band of
  (4.23) (b1 0-2x, a0 +-2 %), every cut-off, rise and window of the readings and a delay of 0 or the
  station's, joined with the station's runs of every reading (``bound_kind`` "linear loop"); cells
  with the sign law: the station's runs of every reading (``bound_kind`` "sampled").
- ``verdict``: ``reproduced`` (best within 30 %), ``differs`` (the printed value inside the bound
  but the table's reading misses it by more), ``unreachable`` (outside the bound).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import numpy as np

from ..analysis.cell_bounds import cell_force, plant_input_loop
from ..analysis.disturbance_response import LOOP_DELAY
from ..analysis.metrics import force_metrics, steady_window
from ..control.builder import RobustnessWarning
from ..model.dob import DobConfig
from ..model.gains import ImpedanceGains
from ..physics.brush import BrushConfig
from ..scenarios import load_scenario, run_config, run_scenario
from . import readings as grid
from .readings import LITERAL, METRICS, MODES, TABLES, WINDOWS, controller_overrides, printed_values, readings, \
    run_key, station_overrides

REPRODUCED_WITHIN = 0.30
BAND_WALLS = [(1.0, 1.0, 1.0)] + [(a0, b1, 1.0) for a0 in (0.98, 1.02) for b1 in (0.0, 1.0, 2.0)]
BOUND_DELAYS = (0.0, LOOP_DELAY)


@functools.lru_cache(maxsize=None)
def is_step(table: str) -> bool:
    """Whether the table's wall is a step (the packaged scenarios do not change during a run)."""
    return any(c.kind == "step" for c in load_scenario(TABLES[table]).wall)


def table_scenario(table: str, rise_time=None):
    """The table's scenario, its steps rising over ``rise_time`` (s) when given."""
    scenario = load_scenario(TABLES[table])
    if rise_time is None:
        return scenario
    wall = [dataclasses.replace(c, rise_time=rise_time) if c.kind == "step" else c for c in scenario.wall]
    return dataclasses.replace(scenario, wall=wall)


def window_metrics(metrics: dict) -> dict:
    """{(metric, window): value} of a run's metrics (NaN where the run has no steady state)."""
    return {(m, w): metrics.get(m if w == "disturbance" else f"{m}_steady", math.nan) for m in METRICS for w in WINDOWS}


def thesis_model_run(job) -> tuple:
    """One run of the thesis's model: ``job`` = (table, run key of ``readings.run_key``)."""
    table, key = job
    mode, cutoff, switching_gain, rise, period = key
    run = run_config(table_scenario(table, rise), mode, "linear",
                     controller_overrides(mode, cutoff, switching_gain, period), station_overrides(period))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobustnessWarning)   # the readings use cut-offs (4.35) admits
        return job, window_metrics(run_scenario(run).metrics)


def physical_run(job) -> tuple:
    """One cell on the multibody station as ``compare`` runs it: ``job`` = (table, mode)."""
    table, mode = job
    return job, window_metrics(run_scenario(TABLES[table], mode, "multibody").metrics)


def thesis_model_jobs(tables) -> list:
    return sorted({(t, run_key(m, r, is_step(t))) for t in tables for m in MODES for r in readings(is_step(t))},
                  key=lambda job: (job[0], str(job[1])))


def value(runs: dict, table: str, mode: str, metric: str, reading) -> float:
    return runs[(table, run_key(mode, reading, is_step(table)))][(metric, reading.window)]


def best_reading(runs: dict, table: str):
    """The reading of ``table`` whose six cells fit the printed ones best (module docstring)."""
    def misfit(reading):
        cells = [value(runs, table, m, k, reading) / printed_values()[(table, m, k)] for m in MODES for k in METRICS]
        return sum(math.log(c) ** 2 for c in cells) if all(c > 0 for c in cells) else math.inf

    return min(readings(is_step(table)), key=misfit)


def wall_signal(scenario, t: np.ndarray) -> np.ndarray:
    """The displacement at the plant's input (m) over ``t``: the wall and, with the brush, its
    eccentricity A sin(omega t) at the commanded speed (both sides alike in these tables)."""
    w = scenario.disturbance.evaluate(t)[:, 0]
    brush = BrushConfig(preset=scenario.brush)
    if brush.active:
        w = w + brush.amplitudes[0] * np.sin(2 * math.pi * scenario.brush_rpm / 60.0 * t)
    return w


def linear_loop_range(table: str, mode: str, gains) -> dict:
    """{metric: (lo, hi)} of an FTIC or FTIC+DOB cell over the band, cut-offs, rises, windows and
    delays (module docstring) whose loop (with the delay's Pade approximant) is stable, from the
    linear loop's forced response."""
    step = is_step(table)
    dt = 2e-3 if step else 5e-3
    walls = []   # (t, w, windows) of each rise: the loops below do not depend on it
    for rise in (grid.RISE_TIMES if step else (None,)):
        scenario = table_scenario(table, rise)
        t = np.arange(0.0, scenario.duration + dt / 2, dt)
        windows = [scenario.metrics_window] + ([] if step else [steady_window(scenario.wall, scenario.duration)])
        walls.append((t, wall_signal(scenario, t), [w for w in windows if w]))
    reference = load_scenario(TABLES[table]).force_reference
    values = {m: [] for m in METRICS}
    for cutoff in (grid.CUTOFFS_HZ if mode != "ftic" else (None,)):
        dob = DobConfig(cutoff_hz=cutoff) if cutoff else None
        for plant in BAND_WALLS:
            for delay in BOUND_DELAYS:
                loop = plant_input_loop(gains, dob, plant, delay)
                if not np.all(np.real(loop.poles()) < 0):   # no steady state, no cell
                    continue
                for t, w, windows in walls:
                    force = reference + cell_force(loop, t, w)
                    force = np.c_[force, force]   # both sides alike
                    for window in windows:
                        metrics = force_metrics(t, force, reference, window)
                        for m in METRICS:
                            values[m].append(metrics[m])
    return {m: (min(v), max(v)) for m, v in values.items()}


def sampled_range(runs: dict, table: str, mode: str) -> dict:
    """{metric: (lo, hi)} over the station's runs of every reading of ``table``."""
    out = {}
    for m in METRICS:
        v = [value(runs, table, mode, m, r) for r in readings(is_step(table))]
        v = [x for x in v if math.isfinite(x)]
        out[m] = (min(v), max(v))
    return out


def verdict(best: float, printed: float, lo: float, hi: float) -> str:
    if abs(best / printed - 1.0) <= REPRODUCED_WITHIN:
        return "reproduced"
    return "differs" if lo <= printed <= hi else "unreachable"


def loop_range_job(job) -> tuple:
    """``linear_loop_range`` of ``job`` = (table, mode), for a process pool."""
    table, mode = job
    return job, linear_loop_range(table, mode, ImpedanceGains.load(load_scenario(TABLES[table]).gains))


def cell_rows(runs: dict, physical: dict, tables=tuple(TABLES), loop_ranges=None) -> list:
    """The rows of ``reproduction.csv``: one per (table, mode, metric), columns of the module docstring;
    ``loop_ranges`` {(table, mode): ``linear_loop_range``} when computed already."""
    rows = []
    for table in tables:
        scenario = load_scenario(TABLES[table])
        best = best_reading(runs, table)
        gains = ImpedanceGains.load(scenario.gains)
        for mode in MODES:
            linear = mode != "ftic+dob+smc"
            loop_range = None if not linear else (loop_ranges or {}).get((table, mode)) or \
                linear_loop_range(table, mode, gains)
            sampled = sampled_range(runs, table, mode)
            steady = dataclasses.replace(best, window="steady")
            literal_steady = dataclasses.replace(LITERAL, window="steady")
            for metric in METRICS:
                lo, hi = sampled[metric]
                if linear:
                    lo, hi = min(lo, loop_range[metric][0]), max(hi, loop_range[metric][1])
                printed = scenario.thesis[mode][metric]
                b = value(runs, table, mode, metric, best)
                rows.append({
                    "table": table, "mode": mode, "metric": metric, "scenario": TABLES[table], "thesis": printed,
                    "thesis_model": value(runs, table, mode, metric, LITERAL), "best": b,
                    "reading": best.label(is_step(table)),
                    "thesis_model_steady": math.nan if is_step(table) else value(runs, table, mode, metric,
                                                                                 literal_steady),
                    "best_steady": math.nan if is_step(table) else value(runs, table, mode, metric, steady),
                    "physical": physical.get((table, mode), {}).get((metric, "disturbance"), math.nan),
                    "bound_lo": lo, "bound_hi": hi, "bound_kind": "linear loop" if linear else "sampled",
                    "verdict": verdict(b, printed, lo, hi)})
    return rows


def ladder_run(job) -> tuple:
    """A rung of ``claims.LADDER`` short of the multibody station: ``job`` = (rung, table, mode, run
    key of the table's best reading). ``contact``: the linear station with our contact (the wall
    pushing the pads, the scenario's own rise), the rest as the thesis's model, the controller as read;
    ``controller``: the linear station as ``compare --plant linear`` runs it."""
    rung, table, mode, key = job
    if rung == "contact":
        _, cutoff, switching_gain, _, period = key
        run = run_config(TABLES[table], mode, "linear", controller_overrides(mode, cutoff, switching_gain, period),
                         {**station_overrides(period), "contact": {"disturbance": "wall-push"}})
    elif rung == "controller":
        run = run_config(TABLES[table], mode, "linear")
    else:
        raise ValueError(f"no such rung {rung!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobustnessWarning)
        return job, window_metrics(run_scenario(run).metrics)
