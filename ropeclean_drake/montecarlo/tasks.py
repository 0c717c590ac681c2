"""Monte-Carlo of the closed loop over ``distributions`` on Dask (``dask.distributed``).

Each task is one (mode, draw): it builds its own diagram from picklable values (the scenario's
name or path, the drawn parameters, the controller overrides), runs it under the safety
supervisor, and returns one row: every drawn parameter, ``std`` and ``max_min`` (N, both pads, over
the scenario's metrics window), ``stable`` (the loop with that plant, and in the DOB modes the DOB
designed on Pn, by Routh-Hurwitz on ``model.loops.loop_polynomial``; delay-free, SMC not
included), ``took_over`` (the supervisor left the controller's mode at any time),
``takeover_reason`` (every cause it saw, ``Status.describe``: overload, obstacle, ...) and ``error``
(empty unless the run raised: the row is kept, its metrics NaN). Rows come back sorted by
(mode, index), so the CSV depends only on the seed.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import os
import sys
import time
import traceback
from pathlib import Path

import dask
import numpy as np
from distributed import Client, LocalCluster, as_completed
from tqdm import tqdm

from ..config import ConfigError, load_dataclass
from ..control import ControllerConfig
from ..model.contact import ContactConfig
from ..model.band import loops_stable
from ..model.loops import plant_rows
from ..physics.brush import BRUSH_PRESETS_M
from ..physics.disturbances import DisturbanceComponent
from ..scenarios import load_scenario, run_config, run_scenario
from ..station.config import SIMULATED_KINDS
from ..status import Status
from .batched_loop import run_grouped
from .distributions import Distributions, draw, load_distributions

ENGINES = ("batched", "drake")
CHUNK_DRAWS = 500   # draws per batched task, cut by draw index (a row never depends on the workers); below
#                     about 500 draws a step costs about the same whatever the count (numpy's cost per call)

RESULT_COLUMNS = ("mode", "plant", "scenario", "std", "max_min", "stable", "took_over", "takeover_reason", "error",
                  "wall_time")


def wall_from_draw(params: dict, duration: float, start: float = 1.0) -> list:
    """The drawn multisine as sine components from ``start``, scaled to the drawn peak-to-peak over
    the run (sampled at 1 ms), and a step at ``start`` that cancels their sum there: the wall starts
    moving from where it was (with the drawn phases alone it jumped by the sum of a_k sin(phase_k),
    tens of mm, within one sample at ``start``)."""
    lines = sorted(int(k[6:-3]) for k in params if k.startswith("wall_f") and k.endswith("_hz"))
    comps = [DisturbanceComponent(kind="sine", amplitude=params[f"wall_a{k}"], frequency=params[f"wall_f{k}_hz"],
                                  phase=params[f"wall_phase{k}"], start=start) for k in lines]
    at_start = sum(float(c.evaluate(np.array([start]))[0]) for c in comps)
    if comps:
        comps.append(DisturbanceComponent(kind="step", amplitude=-at_start, start=start, rise_time=0.0))
    t = np.arange(start, duration, 1e-3)
    total = sum(c.evaluate(t) for c in comps)
    span = float(np.ptp(total)) if len(comps) else 0.0
    scale = params["wall_peak_to_peak_mm"] * 1e-3 / span if span > 0 else 0.0
    return [dataclasses.replace(c, amplitude=c.amplitude * scale) for c in comps]


def contact_overrides(plant: str, ke_scale: float, be_scale: float, a0_scale=(1.0, 1.0)) -> dict:
    """Station overrides that set the contact (``StationConfig.contact``, both stations) to
    ``ContactConfig.scaled(ke_scale, be_scale)``, and on the linear station its servo's a0 per side
    (the multibody station's servo is the unit's physics: it has none)."""
    if plant not in SIMULATED_KINDS:
        raise ConfigError(f"the station must be simulated (linear or multibody), got {plant!r}")
    contact = ContactConfig.scaled(ke_scale, be_scale)
    out = {"contact": {"stiffness": contact.stiffness, "damping": contact.damping}}
    if plant == "linear":
        out["linear"] = {"a0_scale": tuple(a0_scale)}
    return out


def run_arguments(scenario, params: dict, plant: str):
    """(scenario, station_overrides) that put the drawn parameters into ``run_scenario``."""
    station = {"initial_pose": (params["stroke_x1"], 0.0), "noise_seed": params["noise_seed"],
               "load_cell": {"noise_std": params["load_cell_noise_std"]},
               **contact_overrides(plant, params["ke_scale"], params["be_scale"],
                                   (params["a0_scale_left"], params["a0_scale_right"]))}
    changes = {}
    if scenario.brush != "none":
        station["brush"] = {"preset": params["brush"], "side_phase": (params["brush_phase_left"],
                                                                       params["brush_phase_right"]),
                            "amplitude": params["brush_amplitude_scale"] * BRUSH_PRESETS_M[params["brush"]]}
        changes["brush_rpm"] = params["brush_rpm"]
    if "wall_peak_to_peak_mm" in params:
        changes["wall"] = wall_from_draw(params, scenario.duration)
    return (dataclasses.replace(scenario, **changes) if changes else scenario), station


def loops_are_stable(draws, mode: str, controller_config) -> np.ndarray:
    """Per draw, both sides' loops with the drawn plant (``model.loops.plant_in_band``) are stable
    (``model.band.loops_stable``, all the draws' polynomials at once)."""
    gains = controller_config.impedance_gains()
    dob = None if mode == "ftic" else controller_config.dob
    stable = np.ones(len(draws), bool)
    for side in ("left", "right"):
        Np, Dp = plant_rows(*(np.array([d[key] for d in draws], float)
                              for key in (f"a0_scale_{side}", "be_scale", "ke_scale")))
        stable &= loops_stable(gains, Np, Dp, dob)
    return stable


def loop_is_stable(params: dict, mode: str, controller_config) -> bool:
    """Both sides' loops with the drawn plant are stable (``loops_are_stable`` of one draw)."""
    return bool(loops_are_stable([params], mode, controller_config)[0])


def _blank_row(scenario, mode: str, plant: str, params: dict) -> dict:
    """The row a draw starts with: its parameters, its metrics NaN until run."""
    return dict(params, mode=mode, plant=plant, scenario=scenario.name, std=math.nan, max_min=math.nan,
                stable="", took_over="", takeover_reason="", error="")


def _draw_run(scenario, mode: str, plant: str, params: dict, controller_overrides, supervised: bool):
    """(the row a draw starts with, its ``RunConfig``)."""
    row = _blank_row(scenario, mode, plant, params)
    drawn, station = run_arguments(scenario, params, plant)
    run = run_config(drawn, mode, plant, {**(controller_overrides or {}), "allow_unstable_gains": True},
                     station, supervised)
    row["stable"] = loop_is_stable(params, mode, run.controller.scheduled())
    return row, run


def _failed(row: dict, err: Exception) -> dict:
    """The row of a draw whose run raised: kept, its metrics NaN, the error said."""
    row["error"] = f"{type(err).__name__}: {err}".replace("\n", " ")[:300]
    if os.environ.get("ROPECLEAN_DEBUG"):
        traceback.print_exc()
    return row


def run_draw(scenario_ref, mode: str, plant: str, params: dict, controller_overrides=None,
             supervised: bool = True) -> dict:
    """One task: the closed loop with the drawn parameters, under the supervisor unless not
    ``supervised`` (the tuner's runs: half the cost, ``took_over`` left empty); one row. The Drake
    engine: one diagram per draw."""
    start = time.perf_counter()
    scenario = load_scenario(scenario_ref)
    row = _blank_row(scenario, mode, plant, params)
    try:
        row, run = _draw_run(scenario, mode, plant, params, controller_overrides, supervised)
        result = run_scenario(run)
        row.update(std=result.metrics["std"], max_min=result.metrics["max_min"])
        if supervised:
            _, safety = result.extras["safety_mode"]
            row["took_over"] = bool(np.any(safety[:, 0] > 0))
            _, reason = result.extras["safety_reason"]
            row["takeover_reason"] = Status.describe(int(np.bitwise_or.reduce(reason[:, 0].astype(int))))
    except Exception as err:   # keep the row: a draw that breaks the run is a finding, not a crash
        _failed(row, err)
    row["wall_time"] = time.perf_counter() - start
    return row


def run_draws(scenario_ref, mode: str, plant: str, draws, controller_overrides=None, supervised: bool = True) -> list:
    """``run_draw`` for each of ``draws`` (parameter mappings), on the batched engine
    (``batched_loop.BatchedLoop``): the draws that pick the same controller (brush stage) run as one
    compiled loop. A draw the batched engine does not run (``batched_loop.batchable``), or a batch that
    raises, runs on Drake, draw by draw. Rows in the order of ``draws``."""
    start = time.perf_counter()
    scenario = load_scenario(scenario_ref)
    rows, runs = [], []
    for params in draws:
        try:
            row, run = _draw_run(scenario, mode, plant, params, controller_overrides, supervised)
        except Exception as err:
            row = _failed(_blank_row(scenario, mode, plant, params), err)
            run = None
        rows.append(row)
        runs.append(run)
    for k, (done, run, params) in enumerate(zip(run_grouped(runs, metrics=False), runs, draws)):
        if done is None:
            if run is not None:
                rows[k] = run_draw(scenario_ref, mode, plant, params, controller_overrides, supervised)
            continue
        result, n = done
        rows[k].update(result.metrics_of(n, spread=True))
        if supervised:
            rows[k]["took_over"] = bool(result.took_over[n])
            rows[k]["takeover_reason"] = Status.describe(int(result.reason[n]))
    elapsed = (time.perf_counter() - start) / max(len(rows), 1)
    for row in rows:
        row.setdefault("wall_time", elapsed)
    return rows


# pydrake 1.51 never frees a diagram built from Python: a closed-loop run leaks about 9 MB (its
# trajectory sources' samples, measured). On a LocalCluster we start, each worker's nanny therefore
# restarts its worker when it holds WORKER_MEMORY (Dask's memory limit with "terminate"; "pause",
# which would wait forever for leaked memory to come back, is off); the task it was running is run
# again elsewhere, with the same result. (Restarting all workers between chunks with
# ``Client.restart`` was tried: on a loaded machine the workers did not come back within 15 min.)
WORKER_MEMORY = "3GiB"


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, dashboard: str | None = None):
    """A ``dask.distributed.Client``: on ``scheduler`` (an address such as tcp://host:8786) when
    given, else on a ``LocalCluster`` of ``workers`` single-threaded processes (default: one per
    core, each restarted by its nanny at WORKER_MEMORY), closed on exit. The cluster's scheduler
    and workers listen on 127.0.0.1 only, and it serves no dashboard unless ``dashboard`` names an
    address for it (for example 127.0.0.1:8787; a bare :PORT would listen on every interface)."""
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ConfigError(f"montecarlo: workers must be >= 1, got {workers}")
    memory = {"distributed.worker.memory.target": False, "distributed.worker.memory.spill": False,
              "distributed.worker.memory.pause": False, "distributed.worker.memory.terminate": 0.95,
              # a loaded machine (or a run under nice) starves the scheduler's comms: Dask's 30 s
              # connect and TCP timeouts then broke a 1000-draw run; wait longer instead
              "distributed.comm.timeouts.connect": "300s", "distributed.comm.timeouts.tcp": "300s"}
    with dask.config.set(memory), LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address=dashboard, silence_logs=40,
                                               memory_limit=WORKER_MEMORY) as cluster, Client(cluster) as client:
        yield client


def gather(client, calls, progress: bool = False, desc: str = "runs", bar=None, weights=None) -> list:
    """Results of ``calls`` [(function, *args)] run on ``client``, in the order given; ``progress``
    shows a bar of their own, or each finished call moves ``bar`` (a tqdm bar the caller keeps), by
    one or by its entry of ``weights`` (a chunk's number of runs)."""
    calls = list(calls)
    weights = list(weights) if weights is not None else [1] * len(calls)
    results = [None] * len(calls)
    futures = {client.submit(fn, *args, pure=False): k for k, (fn, *args) in enumerate(calls)}
    with tqdm(total=sum(weights), desc=desc, file=sys.stderr, disable=not progress or bar is not None) as own:
        for future in as_completed(futures):
            k = futures[future]
            results[k] = future.result()
            future.release()
            (own if bar is None else bar).update(weights[k])
    return results


BATCH_CHUNK = 12   # calls per task of a function that runs many at once (``fn.batched``) at most
BATCH_TASKS = 4    # and at least this many tasks where there are calls for them


def gather_draws(client, calls, engine: str = "batched", progress: bool = False, desc: str = "runs", bar=None) -> list:
    """``gather`` of ``calls`` [(function, *args)] on the batched engine: ``run_draw`` calls
    [(run_draw, scenario, mode, plant, params, design, supervised)] of one (scenario, mode, plant,
    design, supervised) in tasks of ``CHUNK_DRAWS`` consecutive calls (``run_draws``); the calls of a
    function that has a ``batched`` form (``fn.batched(list of argument tuples) -> list of
    results``: ``calibration.runs.run_cell``, ``tune.nominal_std``) in tasks of consecutive calls,
    at most ``BATCH_CHUNK`` and at least ``BATCH_TASKS`` tasks; the multibody station's and any
    other call one task each. On the Drake engine every call is its own task. A result does not
    depend on its task. Results in the order of ``calls``; the bar moves per call."""
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    calls = [tuple(c) for c in calls]
    if engine == "drake":
        return gather(client, calls, progress, desc, bar)
    groups = {}
    for k, (fn, *args) in enumerate(calls):
        if fn is not run_draw:   # a function with a batched form, or another task (run as it is)
            groups.setdefault(("batched", fn) if getattr(fn, "batched", None) else k, []).append(k)
            continue
        scenario, mode, plant, _, *rest = args
        design, supervised = (list(rest) + [None, True][len(rest):])[:2]
        key = (repr(scenario), mode, plant, repr(design), supervised) if plant == "linear" else k
        groups.setdefault(key, []).append(k)
    chunks, tasks = [], []
    for members in groups.values():
        fn = calls[members[0]][0]
        if fn is not run_draw and getattr(fn, "batched", None):
            size = max(1, min(BATCH_CHUNK, -(-len(members) // BATCH_TASKS)))
            for i in range(0, len(members), size):
                chunks.append(members[i:i + size])
                tasks.append((fn.batched, [calls[k][1:] for k in chunks[-1]]))
            continue
        if fn is not run_draw or calls[members[0]][3] != "linear":
            chunks.append(members)
            tasks.append((_listed, *calls[members[0]]))
            continue
        for i in range(0, len(members), CHUNK_DRAWS):
            part = members[i:i + CHUNK_DRAWS]
            _, scenario, mode, plant, _, *rest = calls[part[0]]
            design, supervised = (list(rest) + [None, True][len(rest):])[:2]
            chunks.append(part)
            tasks.append((run_draws, scenario, mode, plant, [calls[k][4] for k in part], design, supervised))
    results = [None] * len(calls)
    with tqdm(total=len(calls), desc=desc, file=sys.stderr, disable=not progress or bar is not None) as own:
        for part, rows in zip(chunks, gather(client, tasks, bar=own if bar is None else bar, weights=[len(c) for c in chunks])):
            for k, row in zip(part, rows):
                results[k] = row
    return results


def _listed(fn, *args) -> list:
    """[fn(*args)]: a single task's result as a chunk of one."""
    return [fn(*args)]


def run_montecarlo(scenario, modes, samples: int, seed: int = 0, distributions="default", plant: str = "linear",
                   client=None, workers: int | None = None, scheduler: str | None = None,
                   controller_overrides=None, progress: bool = True, indices=None, engine: str = "batched") -> list[dict]:
    """Rows of ``run_draw`` for ``samples`` draws x ``modes``, on ``client`` (or a new one, see
    ``dask_client``); the same draws in every mode. Sorted by (mode, index). ``indices``: run the
    draws of these indices instead of the first ``samples`` (a draw depends only on seed and index,
    so these are the rows a larger run has for them). ``engine``: ``batched`` (the linear station's
    draws in compiled loops, ``gather_draws``) or ``drake`` (one diagram per draw); the rows agree."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"montecarlo: samples must be a whole number >= 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"montecarlo: seed must be a whole number >= 0, got {seed!r}")
    if engine not in ENGINES:
        raise ConfigError(f"montecarlo: engine must be one of {list(ENGINES)}, got {engine!r}")
    if indices is not None:
        indices = list(indices)
        if not indices or any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in indices) \
                or len(set(indices)) != len(indices):
            raise ConfigError(f"montecarlo: indices must be distinct whole numbers >= 0, got {indices!r}")
    dist = distributions if isinstance(distributions, Distributions) else load_distributions(distributions)
    scenario_obj = load_scenario(scenario)
    for mode in modes:   # a bad controller is refused here, once, not in every row
        load_dataclass(ControllerConfig, {"mode": mode, "gains": scenario_obj.gains, **(controller_overrides or {}),
                                          "allow_unstable_gains": True}, "controller")
    ref = scenario if isinstance(scenario, str) else scenario_obj
    brush = scenario_obj.brush if scenario_obj.brush != "none" else None
    draws = [draw(dist, seed, i, brush) for i in (range(samples) if indices is None else indices)]
    tasks = [(mode, params) for mode in modes for params in draws]
    if client is None:
        with dask_client(workers, scheduler) as own:
            return run_montecarlo(ref, modes, samples, seed, dist, plant, own, controller_overrides=controller_overrides,
                                  progress=progress, indices=indices, engine=engine)
    rows = gather_draws(client, [(run_draw, ref, mode, plant, params, controller_overrides) for mode, params in tasks],
                        engine, progress, f"montecarlo {plant}")
    order = {mode: k for k, mode in enumerate(modes)}
    return sorted(rows, key=lambda r: (order[r["mode"]], r["index"]))


def summarise(rows) -> dict:
    """{mode: {n, p50, p95, worst (of std, N), failed, unstable, took_over}} over the rows that ran."""
    out = {}
    for mode in dict.fromkeys(r["mode"] for r in rows):
        mine = [r for r in rows if r["mode"] == mode]
        std = np.array([r["std"] for r in mine if not r["error"]], float)
        ok = std[np.isfinite(std)]
        out[mode] = {"n": len(mine), "p50": float(np.percentile(ok, 50)) if ok.size else math.nan,
                     "p95": float(np.percentile(ok, 95)) if ok.size else math.nan,
                     "worst": float(ok.max()) if ok.size else math.nan,
                     "failed": sum(1 for r in mine if r["error"]),
                     "unstable": sum(1 for r in mine if r["stable"] is False),
                     "took_over": sum(1 for r in mine if r["took_over"] is True)}
    return out


def write_csv(rows, path: Path):
    """One row per draw and mode: ``RESULT_COLUMNS`` (but the wall time, which no seed fixes), then
    the drawn parameters; floats with repr, so equal runs give equal files."""
    params = [k for k in rows[0] if k not in RESULT_COLUMNS]
    extra = sorted({k for r in rows for k in r} - set(params) - set(RESULT_COLUMNS))
    columns = [c for c in RESULT_COLUMNS if c != "wall_time"] + params + extra
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="", extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
