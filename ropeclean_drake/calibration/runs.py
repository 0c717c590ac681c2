"""The runs of a calibration's cells: a thesis scenario with the fitted unknowns applied
(``run_parameters``, ``cell_config``), read as the thesis read it (``run_cell``), on Drake or on the
batched engine (``run_cells``, ``gather_cells``)."""

from __future__ import annotations

import dataclasses
import math

from ..analysis.metrics import force_metrics
from ..control.smc import SmcConfig
from ..model.gains import ImpedanceGains
from ..montecarlo.batched_loop import run_grouped
from ..montecarlo.tasks import contact_overrides, gather_draws
from ..physics.brush import BRUSH_PRESETS_M
from ..scenarios import load_scenario, run_config, run_scenario
from .cells import METRICS

GAIN_SCALED = ("kp", "ki", "B")   # the preset's gains a joint calibration scales (``fit.GAIN_UNKNOWNS``)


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


def cell_config(scenario: str, mode: str, plant: str, gains, params: dict):
    """The ``RunConfig`` of one cell's run (``run_cell``) and whether its metrics are of the load
    cells' readings (a bench scenario) rather than of the true contact force."""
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
    return run_config(sc, mode, plant, controller or None, station), sc.kind == "experiment"


def run_cell(scenario: str, mode: str, plant: str, gains, params: dict) -> dict:
    """One Dask task: ``scenario`` in ``mode`` with the run parameters ``params`` (and the bench's
    ``gains`` when given, on a bench scenario), on Drake; {metric: value} of ``METRICS``, NaN if it
    raised. ``params`` may also hold, for ``examples/calibration_sensitivity.py`` (no fitted cell
    sees them): ``smc_slope_scale``, the SMC's boundary-layer slope as a scale of ``SmcConfig``'s,
    and ``disturbance_scale``, a scale of every wall component's amplitude.

    A bench scenario's metrics are of the load cells' readings (what the thesis's bench recorded),
    a simulation's of the true contact force; ``window`` (s) ends the metrics window that long after
    its start (the step's)."""
    try:
        run, measured = cell_config(scenario, mode, plant, gains, params)
        result = run_scenario(run)
        metrics = force_metrics(result.t, result.force_measured, run.scenario.force_reference,
                                run.scenario.metrics_window) if measured else result.metrics
    except Exception:   # noqa: BLE001 - a point of the search that breaks the run scores NaN (inf cost)
        return {m: math.nan for m in METRICS}
    return {m: float(metrics[m]) for m in METRICS}


def run_cells(calls) -> list:
    """``run_cell`` of each of ``calls`` [(scenario, mode, plant, gains, params)] on the batched
    engine (``batched_loop.run_grouped``: the runs of one controller in one compiled loop); a run
    it does not take, or whose batch raised, on Drake. Results in the order of ``calls``."""
    runs, measured = [], []
    for call in calls:
        try:
            run, reading = cell_config(*call)
        except Exception:   # noqa: BLE001 - run_cell says NaN for it
            run, reading = None, False
        runs.append(run)
        measured.append(reading)
    out = []
    for call, done, reading in zip(calls, run_grouped(runs, metrics=False), measured):
        if done is None:
            out.append(run_cell(*call))
            continue
        result, n = done
        metrics = result.metrics_of(n, measured=reading, spread=True)
        out.append({m: float(metrics[m]) for m in METRICS})
    return out


run_cell.batched = run_cells   # ``tasks.gather_draws`` runs run_cell's calls many at once


def gather_cells(client, calls, engine: str = "batched", progress: bool = False, desc: str = "runs", bar=None) -> list:
    """``gather`` of ``run_cell`` calls [(run_cell, scenario, mode, plant, gains, params)]: on the
    batched engine in tasks of consecutive calls (``run_cells``, ``tasks.gather_draws``), on the
    Drake engine one task per call. Results in the order of ``calls``; the bar moves per run."""
    return gather_draws(client, calls, engine, progress, desc, bar)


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
