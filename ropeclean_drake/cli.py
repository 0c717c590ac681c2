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

    names = args.scenarios or list_scenarios()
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
    result = run_scenario(scenario, args.mode, args.plant, meshcat=meshcat)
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

    from .analysis import sysid
    from .station import StationConfig
    config = StationConfig(kind=args.station)
    fr = sysid.frequency_response_experiment(config, args.freqs, amplitude=args.amplitude)
    pn = sysid.thesis_nominal_plant()
    print(f"{'f (Hz)':>8s} {'|P| (N/mm)':>11s} {'phase':>8s} {'|P/Pn|':>8s}")
    for f, h in zip(fr.freqs_hz, fr.response):
        r = h / pn.frequency_response(f)
        print(f"{f:8.2f} {abs(h) / 1000:11.3f} {np.degrees(np.angle(h)):8.1f} {abs(r):8.3f}")
    fit = sysid.fit_two_pole_one_zero(fr.freqs_hz, fr.response).in_thesis_units()
    print("fit (N, mm): " + ", ".join(f"{k} = {v:.2f}" for k, v in fit.items()))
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
    p.add_argument("--scenarios", nargs="+", help="scenario names (default: all; see `ropeclean scenarios`)")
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

    p = sub.add_parser("scenarios", help="list the packaged scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("sysid", help="frequency-response experiment of Sec. 4.2.1.1 on a station, and the fit")
    p.add_argument("--station", choices=("multibody", "linear"), default="multibody")
    p.add_argument("--freqs", nargs="+", type=float, default=[0.1, 0.2, 0.4, 0.7, 1.0, 1.5], help="Hz")
    p.add_argument("--amplitude", type=float, default=0.008, help="m (default 8 mm)")
    p.set_defaults(func=cmd_sysid)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"ropeclean: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
