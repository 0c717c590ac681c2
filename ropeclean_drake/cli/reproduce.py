"""``ropeclean reproduce``: the simulation tables of Ch. 5 under the thesis's model, then ours."""

from __future__ import annotations

import os
import time
from pathlib import Path


def add_reproduce_parser(sub):
    from ..reproduction.readings import TABLES
    p = sub.add_parser("reproduce", help="Tables 5.2-5.8 under the thesis's own model first, then ours; "
                       "a verdict per cell and per claim of Sec. 5.2",
                       description="Runs the simulation tables of Sec. 5.2 (5.2-5.4 and 5.6-5.8; 5.5 and 5.9 repeat "
                                   "them) on the thesis's own model (the linear station with the wall at the plant's "
                                   "input, F = Pn (u_t + w)) at every reading of what the text leaves free (the "
                                   "sampling period, the cut-off, the step's rise, the SMC's constants, the window), "
                                   "picks the one reading per table that fits it best, bounds each cell over that "
                                   "freedom and the plant band, "
                                   "then applies this project's choices one at a time up to the multibody station. "
                                   "Writes DIR/reproduction.csv (one row per table, mode and metric), "
                                   "DIR/cutoffs.csv (the DOB cells per cut-off, with the test that admits each), "
                                   "DIR/claims.csv (each claim of Sec. 5.2 with its verdict) and DIR/claims.png; "
                                   "with --doc, the page docs/reproduction.md and its figure. About half an hour on "
                                   "2 cores; --reuse picks up an interrupted run.")
    p.add_argument("--out", default="results/reproduce", help="output folder (default results/reproduce)")
    p.add_argument("--doc", metavar="FILE", help="also write the page (the project's docs/reproduction.md)")
    p.add_argument("--readme", metavar="FILE", help="also write the claims' verdicts into FILE's claims block "
                   "(the project's README.md)")
    p.add_argument("--tables", nargs="+", choices=list(TABLES), default=list(TABLES),
                   help="tables to run (default all; the claims need all)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes (default: cores)")
    p.add_argument("--no-multibody", action="store_true",
                   help="skip the multibody runs (the column `physical` and the ladder's last rung stay empty)")
    p.add_argument("--reuse", action="store_true",
                   help="reuse the runs kept in DIR/runs.pickle by an earlier, interrupted run of the same code "
                        "(only the missing ones run); without it every run is done again")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args) -> int:
    from ..reproduction.document import RunStore, reproduce, summary, update_readme, write_outputs, write_page
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    start = time.perf_counter()
    out = Path(args.out)
    store = RunStore(out / "runs.pickle", reuse=args.reuse)
    result = reproduce(tuple(args.tables), args.jobs, args.quiet, not args.no_multibody, store)
    write_outputs(result, out)
    print(summary(result))
    if args.readme:
        if not result["claims"]:
            raise ValueError("--readme needs the claims, which need every table")
        update_readme(Path(args.readme), result["claims"])
    if args.doc:
        write_page(result, Path(args.doc))
    print(f"\n{len(result['runs'])} runs of the thesis's model and the ladder in {time.perf_counter() - start:.0f} s "
          f"({args.jobs} processes); CSVs and figure in {out}/" + (f", page {args.doc}" if args.doc else ""))
    return 0
