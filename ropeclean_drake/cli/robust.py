"""``ropeclean montecarlo``: the closed loop over what varies on a facade, on Dask."""

from __future__ import annotations

import time
from pathlib import Path

ENGINES = ("batched", "drake")   # montecarlo.tasks.ENGINES (a test holds them equal; this module stays light)


def add_engine_argument(p, what: str):
    p.add_argument("--engine", choices=ENGINES, default="batched",
                   help=f"batched (default): the linear station's runs of {what} run many at once in one compiled "
                        "loop derived from the Drake diagram's own laws and matrices (the same results); drake: one "
                        "Drake diagram per run. The multibody station always runs on Drake")


def check_counts(**counts):
    """Refuse (ConfigError, naming the option) a count below 1; None is an option not given."""
    from ..config import ConfigError
    for name, value in counts.items():
        if value is not None and value < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {value}")


def add_montecarlo_parser(sub, modes, plants):
    p = sub.add_parser("montecarlo", help="Monte-Carlo of a scenario over the plant band, contact, brush, noise, "
                       "stroke (and wall) on Dask",
                       description="Draws --samples parameter sets from --distributions (reproducibly from --seed: "
                                   "the results never depend on --workers or scheduling), runs the closed loop "
                                   "under the safety supervisor for each draw in each --mode, and writes "
                                   "DIR/montecarlo.csv (one row per draw and mode: every drawn parameter, std, "
                                   "max_min, whether the loop with that plant is stable, whether the supervisor "
                                   "took over) and DIR/montecarlo.png (STD per mode, the thesis's value marked). "
                                   "Prints p50/p95/worst STD per mode. Runs on a LocalCluster of --workers "
                                   "processes, or on an existing cluster with --scheduler.")
    p.add_argument("--scenario", required=True, help="scenario name (see `ropeclean scenarios`) or YAML file")
    p.add_argument("--mode", nargs="+", choices=modes, default=list(modes), dest="modes",
                   help="controller mode(s) (default: all three)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--samples", type=int, default=100, help="draws per mode (default 100)")
    which.add_argument("--indices", type=int, nargs="+", metavar="I",
                       help="run only the draws of these indices (for example the ones a larger run's CSV shows "
                            "taken over): the same rows as there, for the same seed and distributions")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    p.add_argument("--distributions", default="default",
                   help="packaged set (default, climbing) or a YAML file; keys it leaves out are default's")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask scheduler (e.g. tcp://host:8786) "
                   "instead of a LocalCluster; its workers need this package installed")
    p.add_argument("--dashboard", metavar="HOST:PORT", help="serve the LocalCluster's Dask dashboard there "
                   "(default: none; 127.0.0.1:8787 for this machine only)")
    p.add_argument("--plant", choices=plants, default="linear", help="station (default linear)")
    p.add_argument("--gains", help="a gain preset (thesis-tuned, ...), a controller design (robust) or a gains or "
                   "controller YAML (default: the scenario's gains)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_engine_argument(p, "a mode")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_montecarlo)


def cmd_montecarlo(args) -> int:
    from .. import report
    from ..montecarlo import load_distributions, run_montecarlo, summarise, write_csv
    from ..scenarios import load_scenario

    check_counts(samples=args.samples, workers=args.workers)
    distributions = load_distributions(args.distributions)
    scenario = load_scenario(args.scenario)
    from ..control.designs import controller_overrides
    overrides = controller_overrides(args.gains) if args.gains else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    from ..montecarlo.tasks import dask_client
    with dask_client(args.workers, args.scheduler, args.dashboard) as client:
        rows = run_montecarlo(args.scenario, args.modes, args.samples, args.seed, distributions, args.plant,
                              client=client, controller_overrides=overrides, progress=not args.quiet,
                              indices=args.indices, engine=args.engine)
    elapsed = time.perf_counter() - start
    write_csv(rows, out / "montecarlo.csv")
    summary = summarise(rows)
    report.plot_montecarlo(rows, scenario, out / "montecarlo.png")
    if args.indices:
        shown = args.indices if len(args.indices) <= 8 else args.indices[:3] + ["..."] + args.indices[-2:]
        count = f"{len(args.indices)} chosen draws [{', '.join(map(str, shown))}]"
    else:
        count = f"{args.samples} draws per mode"
    print(f"{scenario.name} on the {args.plant} station, {count} (seed {args.seed}, "
          f"distributions {args.distributions}):")
    print(f"{'mode':14s} {'p50 STD':>9s} {'p95 STD':>9s} {'worst':>9s} {'thesis':>8s}  unstable  took over  failed")
    for mode, s in summary.items():
        thesis = scenario.thesis.get(mode, {}).get("std")
        print(f"{mode:14s} {s['p50']:9.3f} {s['p95']:9.3f} {s['worst']:9.3f} "
              f"{(f'{thesis:8.2f}' if thesis is not None else '       -')}  {s['unstable']:8d}  {s['took_over']:9d}  "
              f"{s['failed']:6d}")
    per_draw = sum(r["wall_time"] for r in rows) / len(rows)
    print(f"{len(rows)} runs in {elapsed:.1f} s ({per_draw:.2f} s of a worker per run); "
          f"{out / 'montecarlo.csv'}, {out / 'montecarlo.png'}")
    failed = [r for r in rows if r["error"]]
    if failed:
        print(f"{len(failed)} run(s) failed, e.g. draw {failed[0]['index']} ({failed[0]['mode']}): {failed[0]['error']}")
    return 0


def add_tune_parser(sub, plants):
    p = sub.add_parser("tune", help="robust tuning: the certified design with the lowest p95 STD over the band",
                       description="Chooses M, B, K, kp, kd, ki, eta, the Q filter's kind and cut-off and the SMC's "
                                   "lambda, switching gain and boundary layer to minimise the "
                                   "95th-percentile STD over the thesis's sinusoidal scenarios and a Monte-Carlo "
                                   "draw (run under the safety supervisor), relative to the thesis-tuned gains. "
                                   "Optuna's TPE (seeded) screens --screen candidates by the linear loop's "
                                   "prediction of --screen-draws draws (a predicted overload or nut speed beyond "
                                   "the supervisor's limit counted against it); the best --budget are simulated. "
                                   "Candidates must pass, before any simulation: Lambda(s) Hurwitz over the "
                                   "contact range, every plant of the band stable with gain margin >= 6 dB and "
                                   "phase margin >= 45 deg, ||W2 T'||_inf < 1, the nut speed within its limit, the "
                                   "SMC's layer slope within its rule; and be no worse than the thesis's own "
                                   "gains on any simulated thesis scenario. The best few are then run on every "
                                   "thesis scenario on --verify-plant, and the best no worse there is written. "
                                   "Then (--stage-trials, default 20) it searches the design's brush stage: "
                                   "above which commanded brush speed (from the thesis scenarios' 100 rpm) the Q "
                                   "cut-off and the SMC's layer change, each candidate simulated under the "
                                   "supervisor on draws stratified by brush severity; --base searches only the "
                                   "stage of a given design. "
                                   "Runs on the Dask client of `montecarlo`. "
                                   "Writes a controller YAML that --gains of simulate, montecarlo and analyse "
                                   "accept.")
    p.add_argument("--screen", type=int, default=300, help="candidates screened analytically (default 300)")
    p.add_argument("--screen-draws", type=int, default=200,
                   help="draws per scenario the screen predicts (default 200)")
    p.add_argument("--budget", type=int, default=8, help="best screened candidates simulated (default 8)")
    p.add_argument("--draws", type=int, default=4, help="random Monte-Carlo draws per scenario and mode (default 4)")
    p.add_argument("--stress", type=int, default=12,
                   help="and the screen's draws with the harshest brush (ke x eccentricity x speed), where the "
                        "takeovers are, per scenario and mode (default 12)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampler and the draws (default 0)")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask scheduler instead of a LocalCluster")
    p.add_argument("--dashboard", metavar="HOST:PORT", help="serve the LocalCluster's Dask dashboard there "
                   "(default: none; 127.0.0.1:8787 for this machine only)")
    p.add_argument("--plant", choices=plants, default="linear", help="station (default linear)")
    p.add_argument("--verify-plant", choices=list(plants) + ["none"], default="multibody",
                   help="station on which the best candidates are checked against the thesis's gains on every "
                        "thesis scenario (default multibody; none skips)")
    p.add_argument("--verify-top", type=int, default=3, help="candidates verified, best first (default 3)")
    p.add_argument("--stage-trials", type=int, default=20,
                   help="brush stages searched for the chosen design, each simulated on --plant (default 20; 0: "
                        "no stage); the best --verify-top are scored again on --verify-plant on the same draws, "
                        "and the one whose worse objective of the two stations is the lowest is written")
    p.add_argument("--stage-draws", type=int, default=32,
                   help="random draws below the stress stratum the stage search simulates per mode (default 32)")
    p.add_argument("--base", metavar="DESIGN",
                   help="skip the screen and the simulated search: search only the brush stage of this controller "
                        "design (robust, or a controller YAML; a stage it has is the first candidate)")
    p.add_argument("--out", required=True, metavar="FILE", help="controller YAML to write")
    add_engine_argument(p, "a candidate (the simulated phase and the stage search)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_tune)


def cmd_tune_stage(args) -> int:
    """``tune --base DESIGN``: the stage search alone; the base's own header comments are kept."""
    import yaml

    from ..control.designs import controller_design_path, controller_overrides
    from ..montecarlo.tasks import dask_client
    from ..montecarlo.stage_search import search_stage, stage_lines, stage_trial_rows

    check_counts(stage_trials=args.stage_trials, stage_draws=args.stage_draws, verify_top=args.verify_top,
                 workers=args.workers)
    base = controller_overrides(args.base)
    if not all(k in base for k in ("gains", "dob", "smc")) or isinstance(base["gains"], str):
        from ..config import ConfigError
        raise ConfigError(f"--base {args.base}: need a controller design with gains, dob and smc mappings")
    source = controller_design_path(args.base)
    header = []
    for line in source.read_text().splitlines():   # the base's own provenance, not that of a stage it had
        if not line.startswith("#") or line.startswith("# base design:"):
            break
        header.append(line)
    start = time.perf_counter()
    with dask_client(args.workers, args.scheduler, args.dashboard) as client:
        found = search_stage(client, base, args.seed, args.stage_trials, args.stage_draws, args.stress,
                             args.screen_draws, args.plant, progress=not args.quiet,
                             verify_plant=None if args.verify_plant == "none" else args.verify_plant,
                             verify_top=args.verify_top, engine=args.engine)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    elapsed = time.perf_counter() - start
    lines = header + [f"# base design: {args.base} (the lines above are its own; a stage it had was the first candidate)",
                      f"# ropeclean tune --base {args.base} --seed {args.seed} --stage-trials {args.stage_trials} "
                      f"--stage-draws {args.stage_draws} --stress {args.stress} --screen-draws {args.screen_draws} "
                      f"--plant {args.plant} --verify-plant {args.verify_plant} --verify-top {args.verify_top} "
                      f"({elapsed:.0f} s)"] + stage_lines(found)
    Path(args.out).write_text("\n".join(lines) + "\n" + yaml.safe_dump(found["design"], sort_keys=False))
    from .. import report
    trials = Path(args.out).with_suffix(".stage_trials.csv")   # every stage searched, to see how the search went
    report.write_csv(stage_trial_rows(found), trials)
    print("\n".join(line[2:] for line in stage_lines(found)))
    print(f"{len(found['trials'])} stages searched in {elapsed:.0f} s")
    print(f"stage: {found['stage']}; design: {args.out}; every stage: {trials}")
    return 0


def cmd_tune(args) -> int:
    from ..montecarlo.tune import BASELINE, tune, tune_warnings, write_design

    if args.base:
        return cmd_tune_stage(args)
    check_counts(budget=args.budget, draws=args.draws, verify_top=args.verify_top, workers=args.workers,
                 screen=args.screen, screen_draws=args.screen_draws)
    start = time.perf_counter()
    from ..montecarlo.tasks import dask_client
    with dask_client(args.workers, args.scheduler, args.dashboard) as client:
        result = tune(args.budget, args.seed, args.draws, client=client, plant=args.plant, progress=not args.quiet,
                      verify_plant=None if args.verify_plant == "none" else args.verify_plant,
                      verify_top=args.verify_top, screen=args.screen, screen_draws=args.screen_draws,
                      stress=args.stress, stage_trials=args.stage_trials, stage_draws=args.stage_draws,
                      engine=args.engine)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_design(result, args.out)
    trials = Path(args.out).with_suffix(".trials.csv")   # every candidate's score, to see how the search went
    from .. import report
    report.write_csv(result["trials"], trials)
    feasible = sum(t["feasible"] for t in result["trials"])
    simulated = sum(t["simulated"] for t in result["trials"])
    print(f"{len(result['trials'])} candidates screened ({feasible} certified, {simulated} simulated) in "
          f"{time.perf_counter() - start:.0f} s; best screen {result['screen']:.3f}; "
          f"best objective {result['objective']:.3f} (the worst case's p95 STD relative to {BASELINE}'s; "
          "< 0.7: 30 % lower in every case)")
    for key, value in sorted(result["p95"].items()):
        print(f"  {key[0]:28s} {key[1]:14s} p95 STD {value:7.3f} N   {BASELINE} {result['baseline_p95'][key]:7.3f} N")
    if result["nominal"]:
        (scenario, mode), (ours, base) = max(result["nominal"].items(), key=lambda kv: kv[1][0] / kv[1][1])
        print(f"nominal ({args.plant}): worst {scenario} {mode} STD {ours:.3f} N against the scenario's own "
              f"gains' {base:.3f} N (no worse: {result['nominal_excess'] <= 0})")
    if result["verified"]:
        (scenario, mode), (ours, base) = max(result["verified"].items(), key=lambda kv: kv[1][0] / kv[1][1])
        print(f"verified ({args.verify_plant}, every thesis scenario): worst {scenario} {mode} STD {ours:.3f} N "
              f"against {base:.3f} N (no worse: {result['verified_ok']})")
    if result.get("stage_search"):
        from ..montecarlo.stage_search import stage_trial_rows
        report.write_csv(stage_trial_rows(result["stage_search"]), Path(args.out).with_suffix(".stage_trials.csv"))
        print(f"brush stage: {result['stage_search']['stage']} (objective {result['stage_search']['objective']:.3f}, "
              f"without it {result['stage_search']['unstaged']['objective']:.3f})")
    for warning in tune_warnings(result):
        print(f"WARNING: {warning}")
    print(f"design: {args.out}; every candidate: {trials}")
    return 0
