"""The calibration model's reach: fit the bench's unknowns for one brush to every cell of
its rows of Table 5.10 at once (FTIC, FTIC+DOB and FTIC+DOB+SMC; max-min and STD), not only the
FTIC cells ``ropeclean calibrate`` fits, and print how close the model can come to each.

This is a bound, not a calibration: nothing is left to predict. If the median error over the DOB
and SMC cells stays large even when they are fitted, no choice of these unknowns makes the model
reproduce the bench's DOB and SMC numbers, and a calibration to the FTIC cells cannot predict them.
With ``--steps``, the same for the simulated steps: their unknowns (rise time, contact damping,
metrics window) fitted to every cell of Tables 5.2 and 5.6 at once.

    python examples/calibration_reach.py --brush spiral [--joint] [--gains thesis-sim] [--max-evals 15]
    python examples/calibration_reach.py --steps [--plant multibody] [--max-evals 15]

``--fit-ftic`` fits the rows' FTIC cells only and predicts the rest, as ``ropeclean calibrate`` does
for that group: a quick look at one group, on either station.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    from ropeclean_drake.calibration import table_cells
    from ropeclean_drake.calibration.cells import BENCH_SINES, SIM_STEPS
    from ropeclean_drake.calibration.fit import BENCH_FIXED, BENCH_GAINS, GAIN_UNKNOWNS, STEP_UNKNOWNS, WALL_SCALE, \
        brush_unknowns, fit_group, predict
    from ropeclean_drake.montecarlo.tasks import dask_client

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--brush", choices=sorted(BENCH_SINES), default="spiral", help="the brush's rows (default spiral)")
    p.add_argument("--gains", choices=BENCH_GAINS, default="thesis-sim", help="the bench's gains (default thesis-sim)")
    p.add_argument("--joint", action="store_true", help="also fit the scales of the gains' kp, ki and B")
    p.add_argument("--steps", action="store_true",
                   help="the simulated steps' rows (Tables 5.2, 5.6) and their unknowns instead of a brush's")
    p.add_argument("--plant", choices=("linear", "multibody"), default="linear",
                   help="the station the cells are simulated on (default linear)")
    p.add_argument("--fit-ftic", action="store_true",
                   help="fit the FTIC cells only and predict the others (as ropeclean calibrate does)")
    p.add_argument("--max-evals", type=int, default=15, help="least-squares iterations (default 15)")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: one per core)")
    args = p.parse_args(argv)
    if args.max_evals < 1:
        p.error("--max-evals must be at least 1")

    if args.steps and args.joint:
        p.error("--joint scales the bench's gains; the simulated steps run the thesis's own")
    if args.steps:
        cells = [c for c in table_cells() if c.scenario in SIM_STEPS]
        unknowns, gains, fixed, label = STEP_UNKNOWNS, None, None, "simulated steps"
    else:
        cells = [c for c in table_cells() if c.scenario in BENCH_SINES[args.brush]]
        unknowns = (GAIN_UNKNOWNS if args.joint else ()) + (WALL_SCALE,) + brush_unknowns(args.brush)
        gains, fixed = args.gains, BENCH_FIXED
        label = f"{args.brush} brush, {args.gains}{' with kp, ki, B scaled' if args.joint else ''}"
    fitted = [c for c in cells if c.mode == "ftic"] if args.fit_ftic else cells
    start = time.perf_counter()
    with dask_client(args.workers) as client:
        fit = fit_group(client, unknowns, fitted, args.plant, gains, fixed=fixed, max_nfev=args.max_evals)
        values = predict(client, cells, {**(fixed or {}), **fit["theta"]}, gains, args.plant) if args.fit_ftic \
            else fit["values"]
    label += f", {args.plant} station"
    print(f"{label}: {len(fitted)} of {len(cells)} cells fitted, "
          f"{len(unknowns)} unknowns, cost {fit['cost']:.4f}, {fit['nfev']} iterations, "
          f"{time.perf_counter() - start:.0f} s")
    for name, value in fit["theta"].items():
        print(f"  {name:18s} {value:8.4g}{'  (on a bound)' if fit['at_bound'][name] else ''}")
    print(f"  {'scenario':24s} {'mode':13s} {'metric':8s} {'thesis':>7s} {'ours':>8s} {'error':>7s}")
    err = {}
    for c in cells:
        ours = values[c.key]
        err[c.key] = ours / c.thesis - 1.0
        print(f"  {c.scenario:24s} {c.mode:13s} {c.metric:8s} {c.thesis:7.2f} {ours:8.2f} {100 * err[c.key]:+6.1f} %")
    for label, keep in (("FTIC", lambda m: m == "ftic"), ("DOB and SMC", lambda m: m != "ftic")):
        e = np.abs([v for k, v in err.items() if keep(k[1])])
        role = "fitted" if not args.fit_ftic or label == "FTIC" else "predicted"
        print(f"{label} cells, {role}: median error {100 * np.median(e):.1f} %, worst {100 * e.max():.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
