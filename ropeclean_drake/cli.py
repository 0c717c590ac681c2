"""``ropeclean``: command-line entry points (each sub-command has ``--help``)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

MODES = ("ftic", "ftic+dob", "ftic+dob+smc")


def _run_one(args):
    from .scenarios import run_scenario
    name, mode, plant = args
    result = run_scenario(name, mode, plant)
    result.extras = {}   # keep what crosses the process boundary small
    return (name, mode), result


def cmd_compare(args) -> int:
    from tqdm import tqdm

    from . import report
    from .scenarios import list_scenarios, load_scenario

    names = args.scenarios or [n for n in list_scenarios() if load_scenario(n).thesis]
    scenarios = {n: load_scenario(n) for n in names}
    jobs = [(n, m, args.plant) for n in names for m in args.modes
            if m in scenarios[n].thesis or not args.thesis_modes_only]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(_run_one, job) for job in jobs]
        for future in tqdm(as_completed(futures), total=len(futures), desc=f"{args.plant} runs",
                           file=sys.stderr, disable=args.quiet):
            key, result = future.result()
            results[key] = result
    rows = report.comparison_rows(results, scenarios)
    print(report.format_table(rows))
    report.write_csv(rows, out / "compare.csv")
    for name in names:
        by_mode = {m: results[(name, m)] for m in MODES if (name, m) in results}
        report.plot_scenario(by_mode, scenarios[name], out / f"{name}.png")
    report.plot_comparison(rows, out / "comparison.png")
    print(f"\n{len(jobs)} runs on the {args.plant} station in {time.perf_counter() - start:.0f} s "
          f"({args.jobs} processes); table, CSV and figures in {out}/")
    return 0


def cmd_simulate(args) -> int:
    from . import report
    from .scenarios import load_scenario, run_scenario

    scenario = load_scenario(args.scenario)
    meshcat = None
    if args.meshcat or args.html:
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
        print(f"Meshcat at {meshcat.web_url()}")
        if args.html:
            meshcat.StartRecording()
    result = run_scenario(scenario, args.mode, args.plant, meshcat=meshcat, supervised=args.supervised)
    if args.html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        Path(args.html).write_text(meshcat.StaticHtml())
        print(f"recording written to {args.html}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure = out / f"{scenario.name}_{args.mode}_{args.plant}.png"
    report.plot_scenario({args.mode: result}, scenario, figure)
    for key in ("max_min", "std", "settling_time", "overshoot", "steady_state_error"):
        print(f"{key:20s} both {result.metrics[key]:9.3f}  left {result.metrics[key + '_left']:9.3f}  "
              f"right {result.metrics[key + '_right']:9.3f}")
    if "safety_mode" in result.extras:
        t, mode = result.extras["safety_mode"]
        took_over = t[mode[:, 0] > 0]
        print("safety supervisor: " + (f"took over from {took_over[0]:.3f} s to {took_over[-1]:.3f} s"
                                       if took_over.size else "never took over"))
    print(f"figure: {figure}  ({scenario.duration:.0f} s simulated in {result.wall_time:.1f} s)")
    return 0


def cmd_scenarios(args) -> int:
    from .scenarios import list_scenarios, load_scenario
    for name in list_scenarios():
        s = load_scenario(name)
        print(f"{name:28s} {s.kind:10s} {s.source:45s} {s.title}")
    return 0


def cmd_sysid(args) -> int:
    import numpy as np

    from . import report
    from .analysis import sysid
    from .station import StationConfig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fixed = sysid.THESIS_FAMILY if args.thesis_family else None
    if args.station in ("multibody", "linear"):
        config = StationConfig(kind=args.station)
        fr = sysid.frequency_response_experiment(config, args.freqs, amplitude=args.amplitude)
        delay = 2.5 * config.control_period if args.delay is None else args.delay
        source = f"{args.station} station, {args.amplitude * 1000:g} mm"
    else:
        t, cmd, force = sysid.load_bench_log(args.station)
        fr = sysid.response_from_log(t, cmd, force, args.freqs if args.freqs_given else None)
        delay = args.delay or 0.0
        source = f"log {args.station}"
    pn = sysid.thesis_nominal_plant()
    print(f"frequency response of {source} (pipeline delay taken out in the fit: {delay * 1000:g} ms)")
    print(f"{'f (Hz)':>8s} {'|P| (N/mm)':>11s} {'phase':>8s} {'|P/Pn|':>8s} {'dphase':>7s}")
    for f, h in zip(fr.freqs_hz, fr.response):
        r = h / pn.frequency_response(f)
        print(f"{f:8.2f} {abs(h) / 1000:11.3f} {np.degrees(np.angle(h)):8.1f} {abs(r):8.3f} {np.degrees(np.angle(r)):7.1f}")
    fit = sysid.fit_two_pole_one_zero(fr.freqs_hz, fr.response, delay=delay, fixed=fixed)
    print("fit (N, mm)" + (" in the thesis's family (a1, b0 fixed)" if fixed else "") + ": "
          + ", ".join(f"{k} = {v:.2f}" for k, v in fit.in_thesis_units().items()))
    for name, b in sysid.inside_thesis_band(fit).items():
        print(f"  {name}: {100 * b['deviation']:+.1f} % from Pn, band +-{100 * b['half_width']:g} %: "
              f"{'inside' if b['inside'] else 'OUTSIDE'}")
    if args.spread and args.station in ("multibody", "linear"):
        models = []
        for x1 in (0.21, 0.275, 0.34):
            cfg = StationConfig(kind=args.station, initial_pose=(x1, 0.0), servo_pose=(0.275, 0.0))
            r = sysid.frequency_response_experiment(cfg, args.freqs, amplitude=args.amplitude)
            models.append(sysid.fit_two_pole_one_zero(r.freqs_hz, r.response, delay=delay, fixed=fixed))
        bands = sysid.coefficient_bands(models)
        print("bands over the stroke (x1 = 0.21, 0.275, 0.34 m; drive gains of 0.275 m):")
        for name, b in bands.items():
            unit = 1000 if name in ("b1", "b0") else 1
            print(f"  {name} = {b['nominal'] / unit:.2f} +- {100 * b['half_width']:.0f} %")
        W2 = sysid.fit_uncertainty_weight(models, pn)
        print(f"fitted uncertainty weight (4.26): W2(s) = {W2}".replace("\n", " "))
    figure = out / "sysid.png"
    report.plot_sysid(fr, fit, figure, source)
    print(f"figure: {figure}")
    return 0


def cmd_spectrum(args) -> int:
    import csv

    from . import report
    from .analysis import spectrum
    from .disturbances import load_distance_log

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.generate:
        t, x = spectrum.climbing_log(duration=args.duration)
        with open(args.log, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time", "distance"])
            writer.writerows(zip(t.round(4), x.round(6)))
        print(f"wrote a synthetic climbing log (9 m/min, obstacles 15/30/40/110 mm) to {args.log}")
    t, x = load_distance_log(Path(args.log), args.time_column, args.value_column)
    spec = spectrum.amplitude_spectrum(t, x, window=args.window, detrend=args.detrend)
    print(f"{args.log}: {len(t)} samples over {t[-1] - t[0]:.1f} s")
    print(f"energy below 0.4 Hz: {100 * spec.energy_share_below(0.4):.1f} %  (thesis: more than 90 %)")
    for share in (0.5, 0.9, 0.99):
        print(f"{100 * share:.0f} % of the energy lies below {spec.frequency_for_share(share):.3f} Hz")
    print("largest peaks: " + ", ".join(f"{f:.3f} Hz ({a * 1000:.2f} mm)" for f, a in spec.peaks(args.peaks)))
    figure = out / "spectrum.png"
    report.plot_spectrum(spec, figure, str(args.log))
    print(f"figure: {figure}")
    return 0


def cmd_taguchi(args) -> int:
    from . import report
    from .analysis import taguchi

    result = taguchi.analyse(taguchi.load_runs(args.data))
    print(f"{'run':>3s} {'A':>2s} {'B':>2s} {'C':>2s} {'n':>3s} {'S/N':>7s} {'printed':>8s} {'Eq.2.1 as printed':>18s}")
    for r in result["runs"]:
        note = "" if r["complete"] else "  (incomplete row)"
        print(f"{r['run']:3d} {r['A']:2d} {r['B']:2d} {r['C']:2d} {r['n']:3d} {r['sn']:7.2f} {r['sn_printed']:8.2f} "
              f"{r['sn_eq_2_1_as_printed']:18.2f}{note}")
    print("\nmean S/N per level (from the data; from the printed S/N)")
    for f, (name, unit, values) in taguchi.FACTORS.items():
        cells = "  ".join(f"{values[k - 1]:g} {unit}: {result['level_means'][f][k]:.3f}"
                          + (f" ({result['level_means_printed'][f][k]:.3f})" if result['level_means_printed'] else "")
                          for k in (1, 2, 3))
        print(f"  {f} {name:14s} {cells}   share {result['shares_percent'][f]:.1f} %")
    print(f"  error (column D) share {result['shares_percent']['error']:.1f} %")
    fmt = lambda o: ", ".join(f"{f}{o[f]}" for f in "ABC")
    print(f"optimum from the data: {fmt(result['optimum'])}; from the printed S/N: "
          f"{fmt(result['optimum_printed']) if result['optimum_printed'] else '-'}; thesis: {fmt(result['thesis_optimum'])}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report.plot_taguchi(result, out / "taguchi.png")
    print(f"figure: {out / 'taguchi.png'}")
    return 0


def cmd_analyse(args) -> int:
    import numpy as np

    from . import report
    from .analysis import crosscheck, loops, rootlocus
    from .control import PRESETS, ImpedanceGains

    gains = ImpedanceGains.load(args.gains)
    tuned = PRESETS["thesis-tuned"]
    ke = args.ke
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"gains {args.gains}: thesis units {gains.in_thesis_units()}")
    print(f"\nStability of Lambda(s), Eq. (4.14), against the contact stiffness ke")
    print(f"{'ke (N/m)':>10s} {'Routh':>8s} {'RHP':>4s} {'max Re(root)':>13s} {'(4.15) holds':>13s}")
    for k in sorted(set([1.0, 10.0, 100.0, 1e3, ke, 1e4, 1e5, 1e6, 1e7])):
        v = loops.check_gains(gains, k)
        print(f"{k:10.4g} {'stable' if v['stable'] else 'UNSTABLE':>8s} {v['routh']['sign_changes']:4d} "
              f"{max(v['roots'].real):13.4g} {str(v['thesis_condition']):>13s}")
    fv = loops.final_values(gains, ke)
    print(f"\nFinal value of E_f (Eq. 4.16): wall step {fv['wall_step']:.3g}, reference step {fv['reference_step']:.3g}")
    print(f"\nGain at which the loop loses stability (others fixed), ke = {ke:g} N/m")
    print(f"{'gain':>6s} {'now':>8s} {'Lambda (ideal)':>15s} {'with Pn':>10s}")
    for name in rootlocus.GAIN_NAMES:
        print(f"{name:>6s} {getattr(gains, name):8.4g} {rootlocus.stability_threshold(gains, name, ke, 'ideal'):15.4g} "
              f"{rootlocus.stability_threshold(gains, name, ke, 'plant'):10.4g}")
    start = PRESETS["thesis-initial"]
    print(f"thesis (Sec. 4.1.3, from ki=5, kd=0.01, kp=5, eta=5): unstable for ki > ~200; ours: ki > "
          f"{rootlocus.stability_threshold(start, 'ki', ke, 'ideal'):.4g} (Lambda), "
          f"{rootlocus.stability_threshold(start, 'ki', ke, 'plant'):.4g} (with Pn)")
    for label, g in (("these gains", gains), ("thesis-tuned", tuned)):
        for loop in ("ideal", "plant"):
            d = rootlocus.dominant_damping(g, ke, loop)
            print(f"dominant poles, {label}, {loop:5s}: zeta = {d['zeta']:.3f}, wn = {d['wn']:.3f} rad/s, "
                  f"overshoot {d['overshoot_percent']:.1f} %")
    print("thesis's tuning target: zeta = 0.5, overshoot <= 25 %")
    m = loops.margins(gains)
    print(f"\nMargins of L = Pn C': gain margin {m['gain_margin']:.3g} ({20 * np.log10(m['gain_margin']):.1f} dB) at "
          f"{m['w_phase_crossover']:.3g} rad/s, phase margin {m['phase_margin_deg']:.1f} deg at {m['w_gain_crossover']:.3g} rad/s")
    print(f"\nRobust stability (small gain), W2 of Eq. (4.27); 'away' = peak over w >= 0.1 rad/s")
    print(f"{'kind':>12s} {'fc Hz':>6s} {'|W2Q| all':>10s} {'away':>7s} {'ok':>4s} {'|W2T1| all':>11s} {'away':>7s} {'ok':>4s}")
    for kind in ("butterworth", "binomial"):
        for r in loops.robust_stability(args.cutoff, gains, kind):
            print(f"{kind:>12s} {r['fc_hz']:6.2f} {r['WQ_whole']:10.3f} {r['WQ_away']:7.3f} {'yes' if r['WQ_stable'] else 'no':>4s} "
                  f"{r['WT_whole']:11.3f} {r['WT_away']:7.3f} {'yes' if r['WT_stable'] else 'no':>4s}")
        print(f"{kind:>12s} largest stable cut-off: DOB alone {loops.largest_stable_cutoff(None, kind):.3g} Hz, "
              f"whole loop {loops.largest_stable_cutoff(gains, kind, key='WT'):.3g} Hz")
    print("note: W2(0) Q(0) = 1 exactly, so the whole-axis norm never falls strictly below 1;"
          " the thesis's 1-2 Hz vs >= 3 Hz verdict concerns the peak away from DC")
    f = np.logspace(-2, 1, 31)
    err = max(np.max(np.abs(np.abs(crosscheck.drake_response(gains, f, fc))
                              / np.abs(loops.closed_loop_from_reference(gains, fc)(2j * np.pi * f)) - 1))
              for fc in (None, args.cutoff[0]))
    print(f"\nDrake Linearize of station + controller vs analytic F/F_ref, 0.01-10 Hz: max |mag ratio - 1| = {err:.2e}")
    report.plot_root_loci(gains, ke, out / "root_locus.png")
    report.plot_bode(gains, args.cutoff, out / "bode.png")
    report.plot_robust(gains, args.cutoff, out / "robust_stability.png")
    print(f"figures: {out}/root_locus.png, bode.png, robust_stability.png")
    return 0


def cmd_bench(args) -> int:
    import numpy as np

    from .hardware.runner import run_bench
    result = run_bench(args.config, args.scenario, args.mode, emulate=args.emulate, realtime=not args.fast,
                       duration=args.duration, log_path=args.log, control_rate=args.rate)
    keep = result.t >= 1.0
    f = result.force[keep] if keep.any() else result.force
    print(f"{result.rows} samples over {result.duration:g} s of bench time in {result.wall_time:.1f} s; "
          f"stopped by: {result.stopped_by}")
    if len(f):
        print(f"force STD {np.nanstd(f):.3f} N, max-min {np.nanmax(f) - np.nanmin(f):.3f} N (from t = 1 s)")
    if result.lateness.size:
        print(f"deadline misses {result.misses} ({100 * result.misses / result.lateness.size:.2f} %), "
              f"lateness p99 {1000 * np.percentile(result.lateness, 99):.2f} ms")
    print(f"log: {result.log}")
    return 0 if result.stopped_by in ("end", "interrupt") else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ropeclean", description=(
        "Force-tracking impedance control with a disturbance observer for a facade-cleaning robot "
        "(Drake). Sub-commands run the thesis's scenarios and experiments."))
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("compare", help="every thesis scenario x controller mode, our numbers beside the thesis's",
                       description="Runs every scenario of Ch. 5 with FTIC, FTIC+DOB and FTIC+DOB+SMC, prints "
                                   "the thesis-style table (max-min, STD, STD reduction against FTIC) with the "
                                   "thesis's numbers beside ours, and writes compare.csv, one force-vs-time figure "
                                   "per scenario and comparison.png into --out.")
    p.add_argument("--plant", choices=("multibody", "linear"), default="multibody",
                   help="station to run on (default multibody; linear is the fast identified plant)")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    p.add_argument("--scenarios", nargs="+", help="scenario names (default: all with thesis numbers; "
                   "see `ropeclean scenarios`)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes (default: cores)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--thesis-modes-only", action="store_true",
                   help="skip modes the thesis did not report for a scenario (Tables 5.11-5.12)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("simulate", help="run one scenario with one mode and draw it")
    p.add_argument("scenario", help="scenario name or YAML file")
    p.add_argument("--mode", choices=MODES, default="ftic+dob+smc")
    p.add_argument("--plant", choices=("multibody", "linear"), default="multibody")
    p.add_argument("--out", default="results")
    p.add_argument("--meshcat", action="store_true", help="watch it in Drake's Meshcat (localhost), real time")
    p.add_argument("--html", metavar="FILE", help="record the Meshcat animation into a standalone HTML file")
    p.add_argument("--supervised", action="store_true", help="with the safety supervisor between controller and station")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("analyse", help="stability, root locus, margins and DOB robust stability of the loops",
                       description="Linearised-loop analysis of Sec. 4.1.2-4.2.1.5: Routh-Hurwitz of Lambda(s) "
                                   "against ke with the thesis's sufficient condition, final values, gain "
                                   "thresholds and dominant damping, margins of Pn C', small-gain robust "
                                   "stability of the DOB against the Q-filter cut-off, and a Drake "
                                   "linearisation cross-check; writes root_locus.png, bode.png and "
                                   "robust_stability.png.")
    p.add_argument("--gains", default="thesis-sim", help="preset (thesis-sim, thesis-tuned, thesis-initial) or "
                   "YAML file giving all of M, B, k0, kp, kd, ki, eta (SI) or M, B, K, ... with 'units: thesis'")
    p.add_argument("--ke", type=float, default=2290.0, help="contact stiffness, N/m (default 2290 = 2.29 N/mm)")
    p.add_argument("--cutoff", type=float, nargs="+", default=[0.5, 1.0, 2.0, 3.0, 5.0], help="Q-filter cut-offs, Hz")
    p.add_argument("--out", default="results/analysis")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("bench", help="run the controller on the hardware station (real or --emulate) in real time",
                       description="Runs a scenario's force reference and brush speed through the controller "
                                   "and the hardware station: EPOS2 drives, load cells and IR sensors on CAN as "
                                   "configured in the bench YAML, or an emulated bench on a virtual bus "
                                   "(--emulate). Logs every sample to CSV, counts deadline misses, and on the end, "
                                   "Ctrl-C, an error or a fault retracts the unit and disables the drives.")
    p.add_argument("--config", default="hardware/bench.yaml")
    p.add_argument("--emulate", action="store_true", help="emulated bench (no hardware needed)")
    p.add_argument("--scenario", default="sim_sine_0.1hz_30mm", help="scenario (its wall motion drives the "
                   "emulated bench; on a real bench only its force reference and brush speed are used)")
    p.add_argument("--mode", choices=MODES, default="ftic+dob")
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--rate", type=float, default=None, help="control rate, Hz (default: the bench's)")
    p.add_argument("--fast", action="store_true", help="emulated only: as fast as possible, not real time")
    p.add_argument("--log", default="results/bench_log.csv")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("scenarios", help="list the packaged scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("sysid", help="frequency-response identification (Sec. 4.2.1.1) on a station or a bench log",
                       description="Runs the 8 mm sine experiment on a simulated station (or reads a bench log "
                                   "CSV with time, command_1, force_1[, command_2, force_2]), prints gain and "
                                   "phase against Pn, fits a two-pole-one-zero model and places it in the band "
                                   "of Eq. (4.23); writes sysid.png.")
    p.add_argument("--station", default="multibody", help="multibody, linear, or a bench log CSV")
    p.add_argument("--freqs", nargs="+", type=float, default=None, help="Hz (default 0.1 0.2 0.4 0.7 1.0 1.5)")
    p.add_argument("--amplitude", type=float, default=0.008, help="m (default 8 mm)")
    p.add_argument("--delay", type=float, default=None, help="known pipeline delay to take out, s "
                   "(default 2.5 control steps for a station, 0 for a log)")
    p.add_argument("--thesis-family", action="store_true", help="fit with a1 and b0 fixed at the thesis's values")
    p.add_argument("--spread", action="store_true", help="also identify at both stroke ends: bands and W2 (4.26)")
    p.add_argument("--out", default="results/sysid")
    p.set_defaults(func=cmd_sysid)

    p = sub.add_parser("spectrum", help="spectrum of a platform-wall distance log (Sec. 5.1.1)")
    p.add_argument("log", help="CSV with a time and a distance column")
    p.add_argument("--generate", action="store_true", help="first write a synthetic climbing log to LOG")
    p.add_argument("--duration", type=float, default=120.0, help="s, with --generate")
    p.add_argument("--time-column", default="time")
    p.add_argument("--value-column", default="distance")
    p.add_argument("--window", default="hann", help="hann (default), hamming, blackman, none")
    p.add_argument("--detrend", default="linear", choices=("linear", "constant", "none"))
    p.add_argument("--peaks", type=int, default=3)
    p.add_argument("--out", default="results/spectrum")
    p.set_defaults(func=cmd_spectrum)

    p = sub.add_parser("taguchi", help="Taguchi analysis of Table 2.2 (or your data)")
    p.add_argument("data", nargs="?", default=None, help="CSV with run, A, B, C, after_1, after_2 (default: Table 2.2)")
    p.add_argument("--out", default="results/taguchi")
    p.set_defaults(func=cmd_taguchi)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "sysid":
        args.freqs_given = args.freqs is not None
        if args.freqs is None:
            args.freqs = [0.1, 0.2, 0.4, 0.7, 1.0, 1.5]
    if getattr(args, "command", None) == "taguchi" and args.data is None:
        from .analysis.taguchi import TABLE_2_2
        args.data = TABLE_2_2
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, OSError) as err:
        print(f"ropeclean: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
