"""How much of a calibration's prediction error is set by what no fitted cell sees.

Three things the thesis does not state, and no FTIC cell can pin, decide predicted cells outright:

- the SMC's constants (the thesis gives no c, K2 or Ks). Ours follow a rule (README, "The control
  laws"): the boundary layer's slope Ks c / phi = 1.5 mm/N is the *largest* the robust test admits,
  so any slope below it is as admissible for the bench. It decides the 16 FTIC+DOB+SMC cells
  (Table 5.10 and the simulated steps) and nothing else;
- the rise of the bench's 50 mm step (Table 5.11). The calibration gives it the simulated step's
  fitted rise (Tables 5.2, 5.6), a simulation's construct; the bench moved its wall with a drive;
- whether the sines' fitted wall scale (below 1: the bench's sines were smaller at the nut than
  stated) holds for the bench's other disturbances too, the 50 mm step and the +-3.5 deg angle
  (Tables 5.11, 5.12), which the calibration takes as stated.

This script takes a calibration's fitted values (``ropeclean calibrate --out DIR`` wrote
``DIR/parameters.csv``), predicts every cell again with one of them changed at a time (the last two
together as well), and prints the predicted cells' median error for each, over all of them and per
group: the span of medians that the same calibration gives over choices the data leave open.
Choosing one of them by its median would fit the predicted cells, so none is a prediction; the span
says how far the data alone can bound the median.

    python examples/calibration_sensitivity.py --from cal/ [--gains thesis-sim] \\
        [--smc-slopes 0.1 0.25 0.5 1] [--bench-rises 0.5 1 2 4] [--no-scaled-others] [--csv FILE]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

GROUPS = (("bench, FTIC+DOB", lambda c: c.scenario.startswith("exp_sine") and c.mode == "ftic+dob"),
          ("bench, FTIC+DOB+SMC", lambda c: c.scenario.startswith("exp_sine") and c.mode == "ftic+dob+smc"),
          ("simulated steps", lambda c: c.scenario.startswith("sim_step")),
          ("Tables 5.11, 5.12", lambda c: c.scenario in ("exp_step_50mm", "exp_angle_3.5deg")))


def read_theta(folder: Path) -> dict:
    """The fitted values of ``folder/parameters.csv`` with the bench's fixed ones."""
    from ropeclean_drake.calibration.fit import BENCH_FIXED
    path = folder / "parameters.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: not found (run `ropeclean calibrate --out {folder}` first)")
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "name" not in rows[0] or "value" not in rows[0]:
        raise SystemExit(f"{path}: no name/value columns")
    return {**BENCH_FIXED, **{r["name"]: float(r["value"]) for r in rows}}


def summary(cells, ours: dict) -> dict:
    """{'all': median |error| of the predicted cells (``outputs.errors``), group name: its median}."""
    from ropeclean_drake.calibration.outputs import errors
    out = {"all": float(np.median(errors(cells, ours, "predict")))}
    out.update({name: float(np.median(errors([c for c in cells if keep(c)], ours, "predict"))) for name, keep in GROUPS})
    return out


def positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def main(argv=None) -> int:
    from ropeclean_drake.calibration import table_cells
    from ropeclean_drake.calibration.fit import BENCH_GAINS, METRICS, run_cell, run_parameters
    from ropeclean_drake.control.smc import SmcConfig
    from ropeclean_drake.calibration.runs import gather_cells
    from ropeclean_drake.montecarlo.tasks import dask_client

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--from", dest="folder", type=Path, required=True, metavar="DIR",
                   help="a calibration's output folder (its parameters.csv)")
    p.add_argument("--gains", choices=BENCH_GAINS, default="thesis-sim",
                   help="the bench gains that calibration kept (it prints them; default thesis-sim)")
    p.add_argument("--plant", choices=("linear", "multibody"), default="linear", help="station (default linear)")
    p.add_argument("--smc-slopes", type=positive, nargs="+", default=[0.1, 0.25, 0.5, 1.0], metavar="SCALE",
                   help="SMC layer slopes as scales of ours (1.5 mm/N, the largest the robust test admits; "
                        "default 0.1 0.25 0.5 1)")
    p.add_argument("--bench-rises", type=positive, nargs="+", default=[0.5, 1.0, 2.0, 4.0], metavar="S",
                   help="rise times (s) of the bench's 50 mm step (default 0.5 1 2 4; 0.5 s is 50 mm at the "
                        "drives' 0.1 m/s)")
    p.add_argument("--no-scaled-others", action="store_true",
                   help="leave out the variant with the sines' wall scale applied to the bench's step and angle")
    p.add_argument("--csv", type=Path, metavar="FILE",
                   help="also write every variant's predicted cells (variant, scenario, mode, metric, thesis, ours, "
                        "error) to FILE")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: one per core)")
    args = p.parse_args(argv)

    theta = read_theta(args.folder)
    cells = table_cells()
    runs = sorted({(c.scenario, c.mode) for c in cells})
    slope = SmcConfig().layer_slope * 1e3
    variants = [("as calibrated", {})]
    variants += [(f"SMC slope x {s:g} ({s * slope:.2g} mm/N)", {"smc": s}) for s in args.smc_slopes if s != 1.0]
    variants += [(f"bench step rise {r:g} s", {"rise": r}) for r in args.bench_rises]
    others = ("exp_step_50mm", "exp_angle_3.5deg")
    if not args.no_scaled_others and "wall_scale" in theta:
        variants.append((f"step, angle x the wall scale {theta['wall_scale']:.2g}", {"others": theta["wall_scale"]}))
        variants += [(f"  and the step's rise {r:g} s", {"others": theta["wall_scale"], "rise": r})
                     for r in args.bench_rises]

    def parameters(scenario, mode, change):
        params = run_parameters(scenario, theta)
        if "smc" in change and mode == "ftic+dob+smc":
            params["smc_slope_scale"] = change["smc"]
        if "rise" in change and scenario == "exp_step_50mm":
            params["rise_time"] = change["rise"]
        if "others" in change and scenario in others:
            params["disturbance_scale"] = change["others"]
        return params

    start = time.perf_counter()
    base, changed = {}, {}   # changed[label]: the values of the runs that variant touched
    with dask_client(args.workers) as client:
        for label, change in variants:
            # only the runs a change touches are run again
            todo = [(s, m) for s, m in runs if not base or parameters(s, m, change) != parameters(s, m, {})]
            results = gather_cells(client, [(run_cell, s, m, args.plant, args.gains, parameters(s, m, change))
                                            for s, m in todo])
            values = {(s, m, metric): r[metric] for (s, m), r in zip(todo, results) for metric in METRICS}
            if not base:
                base = values
            changed[label] = values
    names = ["all"] + [n for n, _ in GROUPS]
    print(f"{args.folder}: {args.gains}, {args.plant} station, {sum(c.role == 'predict' for c in cells)} "
          f"predicted cells, {time.perf_counter() - start:.0f} s")
    print(f"  {'variant':40s} " + " ".join(f"{n:>20s}" for n in ["median, all"] + names[1:]))
    table = []
    for label, _ in variants:
        ours = {**base, **changed[label]}
        row = summary(cells, ours)
        print(f"  {label:40s} " + " ".join(f"{100 * row[n]:19.1f}%" for n in names))
        table += [{"variant": label.strip(), "scenario": c.scenario, "mode": c.mode, "metric": c.metric,
                   "thesis": c.thesis, "ours": ours[c.key], "error": ours[c.key] / c.thesis - 1.0}
                  for c in cells if c.role == "predict"]

    # The SMC's slope touches only the FTIC+DOB+SMC runs, the others only Tables 5.11 and 5.12's:
    # any SMC variant with any bench variant is the union of their runs, exactly.
    smc = [label for label, change in variants if "smc" in change] + [variants[0][0]]
    bench = [label for label, change in variants if "smc" not in change]
    best = min(((a, b) for a in smc for b in bench),
               key=lambda ab: summary(cells, {**base, **changed[ab[0]], **changed[ab[1]]})["all"])
    ours = {**base, **changed[best[0]], **changed[best[1]]}
    row = summary(cells, ours)
    print(f"the most favourable of these choices together: {best[0].strip()}; {best[1].strip()}: "
          f"median {100 * row['all']:.1f} % over the predicted cells")
    for c in cells:
        if c.role == "predict":
            print(f"  {c.scenario:24s} {c.mode:13s} {c.metric:8s} {c.thesis:7.2f} {ours[c.key]:8.2f} "
                  f"{100 * (ours[c.key] / c.thesis - 1):+7.1f} %")
    if args.csv:
        from ropeclean_drake.report import write_csv
        write_csv(table, args.csv)
        print(f"every variant's cells: {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
