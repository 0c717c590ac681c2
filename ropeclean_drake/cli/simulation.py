"""``ropeclean compare | simulate | scenarios``: the thesis's scenarios (Ch. 5)."""

from __future__ import annotations

import dataclasses
import sys
import time
import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from ..control.builder import MODES

PROGRESS_EVERY = 1.0   # s of wall time between two updates of compare's progress bar


def local_meshcat():
    """A Meshcat server on this machine only (localhost, a free port): pydrake's default listens on
    every interface."""
    from pydrake.geometry import Meshcat, MeshcatParams
    return Meshcat(MeshcatParams(host="localhost", port=0))


_SIMULATED = None   # in a compare worker: the shared count of simulated seconds (a multiprocessing.Value)


def _count_simulated(counter):
    global _SIMULATED
    _SIMULATED = counter


def _run_one(args):
    from ..control.designs import controller_overrides
    from ..scenarios import run_scenario
    name, mode, plant, design = args
    told = [0.0]

    def progress(t):   # add this run's simulated seconds since the last call to the shared count
        with _SIMULATED.get_lock():
            _SIMULATED.value += t - told[0]
        told[0] = t
    result = run_scenario(name, mode, plant, controller_overrides=controller_overrides(design) if design else None,
                          progress=progress if _SIMULATED is not None else None)
    result.extras = {}   # keep what crosses the process boundary small
    return (name, mode, design), result


def cmd_compare(args) -> int:
    from tqdm import tqdm

    from .. import report
    from ..scenarios import list_scenarios, load_scenario

    names = args.scenarios or [n for n in list_scenarios() if load_scenario(n).thesis]
    scenarios = {n: load_scenario(n) for n in names}
    jobs = [(n, m, args.plant, None) for n in names for m in args.modes
            if m in scenarios[n].thesis or not args.thesis_modes_only]
    if args.robust:   # the robust design beside the thesis's gains, in the DOB modes
        jobs += [(n, m, args.plant, args.robust) for n, m, _, _ in jobs if m != "ftic"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results, robust = {}, {}
    remaining = {name: sum(1 for job in jobs if job[0] == name and job[3] is None) for name in names}
    simulated = multiprocessing.Value("d", 0.0)
    bar = tqdm(total=round(sum(scenarios[j[0]].duration for j in jobs)), unit="s simulated",
               desc=f"{len(jobs)} {args.plant} runs", file=sys.stderr, disable=args.quiet)
    with ProcessPoolExecutor(max_workers=args.jobs, initializer=_count_simulated, initargs=(simulated,)) as pool:
        # longest runs first, so that no process idles at the end; each scenario's figure is drawn
        # as soon as its last mode is in, while the other runs go on
        pending = {pool.submit(_run_one, job) for job in sorted(jobs, key=lambda j: -scenarios[j[0]].duration)}
        figures = []
        while pending:   # the bar moves with the simulated seconds, every PROGRESS_EVERY s of wall time
            done, pending = wait(pending, timeout=PROGRESS_EVERY, return_when=FIRST_COMPLETED)
            bar.n = round(simulated.value, 1)
            bar.refresh()
            for future in done:
                (name, mode, design), result = future.result()
                if design:
                    robust[(name, mode)] = result
                    continue
                results[(name, mode)] = result
                remaining[name] -= 1
                if not remaining[name]:
                    figures.append(pool.submit(report.plot_scenario, {m: results[(name, m)] for m in MODES
                                                                      if (name, m) in results},
                                               scenarios[name], out / f"{name}.png"))
        bar.close()
        rows = report.comparison_rows(results, scenarios, robust)
        report.plot_comparison(rows, out / "comparison.png")
        for figure in figures:
            figure.result()
    print(report.format_table(rows))
    report.write_csv(rows, out / "compare.csv")
    print(f"\n{len(jobs)} runs on the {args.plant} station in {time.perf_counter() - start:.0f} s "
          f"({args.jobs} processes); table, CSV and figures in {out}/")
    return 0


def cmd_simulate(args) -> int:
    from .. import report
    from ..scenarios import load_scenario, run_scenario

    scenario = load_scenario(args.scenario)
    meshcat = None
    if args.meshcat or args.html:
        meshcat = local_meshcat()
        print(f"Meshcat at {meshcat.web_url()} ({'live, real time' if args.meshcat else 'recording'})", flush=True)
        if args.html:
            meshcat.StartRecording(set_visualizations_while_recording=bool(args.meshcat))
    overrides = {}
    if args.gains:
        overrides["gains"] = args.gains
    dob = {k: v for k, v in (("cutoff_hz", args.cutoff), ("kind", args.q_kind)) if v is not None}
    if dob:
        overrides["dob"] = dob
    from tqdm import tqdm
    with tqdm(total=scenario.duration, unit=" s simulated", desc=f"{scenario.name}, {args.mode}", file=sys.stderr,
              leave=False, bar_format="{desc}: {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]") as bar:
        def progress(t):
            bar.n = t
            bar.refresh()
        if args.panel:
            result = _run_with_panel(args, scenario, overrides, meshcat)
            if not hasattr(result, "metrics"):     # stopped, or the panel did not start: its exit code
                return result
        else:
            result = run_scenario(scenario, args.mode, args.plant, controller_overrides=overrides, meshcat=meshcat,
                                  supervised=args.supervised, realtime=args.pace if args.meshcat else False,
                                  progress=progress)
    if args.html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        html = Path(args.html).resolve()
        html.parent.mkdir(parents=True, exist_ok=True)
        html.write_text(meshcat.StaticHtml())
        print(f"Meshcat recording: {html} (open it in a browser; press play in its Animation panel)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure = out / f"{scenario.name}_{args.mode}_{args.plant}.png"
    report.plot_scenario({args.mode: result}, scenario, figure)
    for key, unit in metric_rows(scenario):
        print(f"{key + ' (' + unit + ')':24s} both {result.metrics[key]:9.3f}  left {result.metrics[key + '_left']:9.3f}  "
              f"right {result.metrics[key + '_right']:9.3f}")
    if args.csv:
        write_time_series(result, Path(args.csv), scenario)
        print(f"time series: {args.csv}")
    if "safety_mode" in result.extras:
        t, mode = result.extras["safety_mode"]
        took_over = t[mode[:, 0] > 0]
        print("safety supervisor: " + (f"took over from {took_over[0]:.3f} s to {took_over[-1]:.3f} s"
                                       if took_over.size else "never took over"))
    print(f"figure: {figure}  ({scenario.duration:.0f} s simulated in {result.wall_time:.1f} s)")
    if args.meshcat and not args.no_wait:
        print(f"serving Meshcat at {meshcat.web_url()}; Ctrl-C to exit", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            print("closed")
    return 0


def _run_with_panel(args, scenario, overrides, meshcat):
    """``simulate --panel``: the run paced at ``--pace``, the bench's log written as it goes to
    OUT/<scenario>_<mode>_<plant>_log.csv and followed by the front panel. The Result, or the exit
    code when the run was stopped (or the panel could not start)."""
    from ..realtime.live_simulation import run_live
    from .bench import start_panel
    args.meshcat_url = meshcat.web_url() if meshcat is not None else None
    panel = start_panel(args)
    if panel is False:
        return 2
    log = Path(args.out) / f"{scenario.name}_{args.mode}_{args.plant}_log.csv"
    try:
        live = run_live(scenario, args.mode, args.plant, log, overrides, args.supervised, meshcat, args.pace,
                        on_log=panel.follow, extra_settings={"meshcat": args.meshcat_url} if args.meshcat_url else None)
    finally:
        panel.close()
    print(f"log: {live.log} (a page of it: ropeclean report {live.log})")
    if live.result is None:
        print(f"stopped by: {live.stopped_by}\nexit code {live.exit_code}")
        return live.exit_code
    return live.result


def metric_rows(scenario):
    """(metric, unit) to print: max-min and STD always; settling time, overshoot and steady-state
    error only where the wall comes to rest (steps, ramps); a wall of sines adds the steady-state
    window's max-min and STD (``analysis.metrics.steady_window``)."""
    from ..analysis.metrics import steady_window
    rows = [("max_min", "N"), ("std", "N")]
    if scenario.wall and all(c.kind in ("step", "ramp") for c in scenario.wall):
        rows += [("settling_time", "s"), ("overshoot", "N"), ("steady_state_error", "N")]
    elif steady_window(scenario.wall, scenario.duration):
        rows += [("max_min_steady", "N"), ("std_steady", "N")]
    return rows


def write_time_series(result, path: Path, scenario=None):
    """t (s), the wall's offset (m, toward the unit) and angle (rad) of ``scenario``, true and
    measured forces (N), nut commands (m), status, and the DOB estimate (m) when the mode has one,
    one row per control period."""
    import csv

    import numpy as np
    columns = {"time_s": result.t}
    if scenario is not None:
        wall = scenario.disturbance.evaluate(result.t)
        columns.update({"wall_offset_m": wall[:, 0], "wall_angle_rad": wall[:, 1]})
    columns |= {"force_1_N": result.force[:, 0], "force_2_N": result.force[:, 1],
               "force_measured_1_N": result.force_measured[:, 0], "force_measured_2_N": result.force_measured[:, 1],
               "q_cmd_1_m": result.command[:, 0], "q_cmd_2_m": result.command[:, 1], "status": result.status}
    if "dob_estimate" in result.extras:
        t_est, est = result.extras["dob_estimate"]
        for side in range(2):
            columns[f"dob_estimate_{side + 1}_m"] = np.interp(result.t, t_est, est[:, side])
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(list(columns))
        for row in zip(*columns.values()):
            writer.writerow([f"{v:.9g}" for v in row])


def cmd_scenarios(args) -> int:
    from ..scenarios import list_scenarios, load_scenario
    for name in list_scenarios():
        s = load_scenario(name)
        print(f"{name:28s} {s.kind:10s} {s.source:45s} {s.title}")
    return 0


def cmd_presets(args) -> int:
    """The names ``--gains`` takes: gain presets (``model.gains.PRESETS``) and packaged controller
    designs (``control.designs``), each with its values."""
    from ..config import load_dataclass
    from ..control import PRESETS, ControllerConfig
    from ..control.designs import controller_designs, controller_overrides
    print("gain presets (thesis units: M N s^2/mm, B N s/mm, K N/mm; kp, kd s, ki 1/s, eta)")
    for name, gains in PRESETS.items():
        print(f"  {name:16s} " + "  ".join(f"{k} {v:g}" for k, v in gains.in_thesis_units().items()))
    print("controller designs (gains in SI: M kg, B N s/m, k0 N/m)")
    for name in controller_designs():
        design = load_dataclass(ControllerConfig, controller_overrides(name), name)
        gains = design.impedance_gains()
        print(f"  {name:16s} " + "  ".join(f"{k} {v:.4g}" for k, v in dataclasses.asdict(gains).items()))
        smc = design.smc
        print(f"  {'':16s} dob {design.dob.kind} {design.dob.cutoff_hz:g} Hz; smc {smc.kind}, c {smc.c:g}, "
              f"lambda {smc.lam:g} 1/s, Ks {smc.switching_gain:g} m, layer {smc.boundary_layer:g} N")
        for stage in design.brush_schedule:
            print(f"  {'':16s} above {stage.above_rpm:g} rpm: " + ", ".join(
                f"{k} {v}" for k, v in dataclasses.asdict(stage).items() if k != "above_rpm" and v))
    return 0
