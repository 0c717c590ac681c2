"""``ropeclean calibrate``: fit the bench's unknowns to the thesis's FTIC cells, predict the rest."""

from __future__ import annotations

import time
from pathlib import Path

from .robust import add_engine_argument


def add_calibrate_parser(sub, plants):
    p = sub.add_parser("calibrate", help="fit the bench's unknowns to the thesis's FTIC cells, predict the DOB and "
                       "SMC cells",
                       description="Fits the test bench's unknowns (the amplitude of its sines as a scale of "
                                   "the stated 30 mm and, per brush, the contact stiffness within the Monte-Carlo's "
                                   "band on glass, the brush's eccentricity and the load cells' reading noise) to the "
                                   "FTIC cells of Table 5.10 (max-min and "
                                   "STD at 0.1 and 0.4 Hz, read from the load cells), for each candidate of the gains "
                                   "the bench ran (the best is kept), and the step's rise time, contact damping and "
                                   "metrics window to the FTIC cells of Tables 5.2 and 5.6 (scipy least_squares, "
                                   "bounded; the runs in parallel on Dask). With those fixed it predicts the FTIC+DOB "
                                   "and FTIC+DOB+SMC cells of the same tables and Tables 5.11 and 5.12, and checks the "
                                   "thesis's claims (the DOB's 58 % and 66 % cuts, the SMC's 65 % and 71 %, the step's "
                                   "62 %). Writes DIR/calibration.csv, DIR/parameters.csv, DIR/brush_shares.csv (the "
                                   "brush's share of each bench FTIC reading against the most the thesis's DOB cells "
                                   "allow) and DIR/calibration.png.")
    p.add_argument("--plant", choices=plants, default="linear",
                   help="station (default linear: a thousand runs or so per gains candidate; a multibody run "
                        "runs on Drake and costs about 5 times a linear one there)")
    p.add_argument("--gains", nargs="+", default=None, metavar="PRESET",
                   help="candidates for the gains the bench ran (default: thesis-tuned thesis-sim thesis-initial)")
    p.add_argument("--joint", action="store_true",
                   help="also fit one controller for every brush: scales of the preset's kp, ki and "
                        "impedance damping B")
    p.add_argument("--brush-bound", action="store_true",
                   help="also hold each brush's share of the bench's FTIC readings under the most the thesis's "
                        "FTIC+DOB STD cells allow (its simulations amplify the brush 1.82x under the DOB). The FTIC "
                        "cells alone cannot tell the brush's ripple from the wall's error; with this bound the DOB "
                        "STD cells enter the fit as upper bounds, and are no longer independent predictions")
    p.add_argument("--max-evals", type=int, default=30, help="least-squares iterations per group (default 30)")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask scheduler instead of a LocalCluster")
    p.add_argument("--dashboard", metavar="HOST:PORT", help="serve the LocalCluster's Dask dashboard there "
                   "(default: none; 127.0.0.1:8787 for this machine only)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--doc", metavar="FILE", help="also write the results into FILE's calibration block "
                   "(the project's docs/calibration.md)")
    add_engine_argument(p, "the fit, the predictions and the brush shares")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    import numpy as np

    from ..calibration import BENCH_GAINS, calibrate, predict, table_cells
    from ..calibration.fit import brush_shares
    from .. import report
    from ..calibration import outputs
    from ..montecarlo.tasks import dask_client
    from .robust import check_counts

    check_counts(max_evals=args.max_evals, workers=args.workers)
    if args.doc:   # refuse a page without the block now, not after the fit
        outputs.check_doc(args.doc)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cells = table_cells()
    start = time.perf_counter()
    print(f"calibrating on the {args.plant} station: {sum(c.role == 'fit' for c in cells)} fitted cells, "
          f"{sum(c.role == 'predict' for c in cells)} predicted")
    with dask_client(args.workers, args.scheduler, args.dashboard) as client:
        result = calibrate(client, cells, args.plant, tuple(args.gains or BENCH_GAINS), args.max_evals,
                           joint=args.joint, brush_bound=args.brush_bound, bars=True, engine=args.engine)
        ours = predict(client, cells, result["theta"], result["gains"], args.plant, progress=True, engine=args.engine)
        shares = brush_shares(client, result["theta"], result["gains"], args.plant, progress=True, engine=args.engine)
    report.write_csv(outputs.cell_rows(cells, ours), out / "calibration.csv")
    params = outputs.parameter_rows(result)
    report.write_csv(params, out / "parameters.csv")
    fit_err, pred_err = outputs.errors(cells, ours, "fit"), outputs.errors(cells, ours, "predict")
    outputs.plot(cells, ours, out / "calibration.png",
                 f"calibrated on the {args.plant} station (bench gains {result['gains']})")
    print(f"bench gains: {result['gains']} (total cost per candidate: "
          + ", ".join(f"{g} {c:.3f}" for g, c in result["costs"].items()) + ")")
    print(f"{'unknown':18s} {'value':>9s}  {'1-sigma':>19s}  {'bounds':>15s}  pinned  at bound")
    for p in params:
        print(f"{p['name']:18s} {p['value']:9.4g}  [{p['sigma_low']:8.4g}, {p['sigma_high']:8.4g}]  "
              f"[{p['low_bound']:g}, {p['high_bound']:g}]{'':>4s}{str(p['pinned']):>6s}  {p['at_bound']}")
    print(f"fitted cells: {fit_err.size}, worst error {100 * fit_err.max():.1f} % "
          f"({int(np.sum(fit_err <= 0.10))} within 10 %)")
    print(f"predicted cells: {pred_err.size}, median error {100 * np.median(pred_err):.1f} % (goal <= 30 %)")
    print("  not seen by any fitted cell, and deciding predicted ones: the SMC's constants, the rise of the bench's "
          f"step, the scale of its step and angle (examples/calibration_sensitivity.py --from {out} --gains "
          f"{result['gains']} predicts again over them)")
    for row in outputs.claim_rows(cells, ours):
        verdict = "reproduced" if row["reproduced"] else "not reproduced on our model"
        print(f"  {row['claim']:52s} thesis {row['thesis_percent']:5.1f} %, ours {row['ours_percent']:6.1f} %: {verdict}")
    share_rows = outputs.brush_share_rows(shares)
    report.write_csv(share_rows, out / "brush_shares.csv")
    print("the brush's share of each FTIC reading's variance, ours against the most the thesis's FTIC+DOB cell allows:")
    for row in share_rows:
        print(f"  {row['scenario']:24s} {100 * row['ours']:5.1f} %  (at most {100 * row['thesis_bound']:4.1f} %)")
    if args.doc:
        command = (f"ropeclean calibrate --plant {args.plant} --max-evals {args.max_evals}"
                   + (f" --gains {' '.join(args.gains)}" if args.gains else "") + (" --joint" if args.joint else "")
                   + (" --brush-bound" if args.brush_bound else "") + f" --doc {args.doc}")
        outputs.write_doc(args.doc, outputs.doc_block(command, args.plant, result, cells, ours, params, share_rows))
        print(f"results written into {args.doc}")
    print(f"{time.perf_counter() - start:.0f} s; {out / 'calibration.csv'}, {out / 'parameters.csv'}, "
          f"{out / 'brush_shares.csv'}, {out / 'calibration.png'}")
    return 0
