"""``ropeclean reproduce``'s work: the runs (in processes), then ``reproduction.csv``,
``cutoffs.csv``, ``claims.csv``, the figure of the claims' cuts and the page (docs/reproduction.md)."""

from __future__ import annotations

import csv
import math
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from ..model import loops
from ..textblock import replace_block
from ..model.dob import DobConfig
from ..model.gains import ImpedanceGains
from ..scenarios import load_scenario
from .cells import best_reading, cell_rows, is_step, ladder_run, loop_range_job, physical_run, thesis_model_jobs, \
    thesis_model_run
from .claims import LADDER, claim_rows
from .readings import LITERAL, MODES, PERIOD, TABLES, run_key

CUTOFF_TABLE_HZ = (0.5, 1.0, 1.3, 1.5, 1.55, 1.65, 2.0)
PAGE_FIGURE = "reproduction_claims.png"   # beside the page (``write_page``)


class RunStore:
    """The runs done so far, by (function, job), kept in ``path`` (a pickle) after each batch when
    given, so that an interrupted ``reproduce`` started again with ``reuse`` only runs what is missing."""

    def __init__(self, path: Path | None = None, reuse: bool = False):
        self.path, self.done = path, {}
        if reuse and path is not None and path.exists():
            with open(path, "rb") as f:
                self.done = pickle.load(f)

    def map(self, fn, jobs, processes: int, label: str, quiet: bool) -> dict:
        """{job: fn(job)'s result} over ``jobs``, in ``processes`` processes (0: this one)."""
        from tqdm import tqdm
        todo = [job for job in jobs if (fn.__name__, job) not in self.done]
        if processes == 0:
            results = (fn(job) for job in todo)
        else:
            pool = ProcessPoolExecutor(max_workers=processes)
            results = (future.result() for future in as_completed([pool.submit(fn, job) for job in todo]))
        try:
            for job, result in tqdm(results, total=len(todo), desc=label, file=sys.stderr, disable=quiet):
                self.done[(fn.__name__, job)] = result
        finally:
            if processes:
                pool.shutdown(cancel_futures=True)
            self.save()
        return {job: self.done[(fn.__name__, job)] for job in jobs}

    def save(self):
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "wb") as f:
                pickle.dump(self.done, f)


def reproduce(tables=tuple(TABLES), processes: int = 2, quiet: bool = False, multibody: bool = True,
              store: RunStore | None = None) -> dict:
    """Every run ``ropeclean reproduce`` needs (``run_all``), and its rows (``tabulate``)."""
    return tabulate(run_all(tables, processes, quiet, multibody, store), tables)


def run_all(tables=tuple(TABLES), processes: int = 2, quiet: bool = False, multibody: bool = True,
            store: RunStore | None = None) -> dict:
    """The runs: ``runs`` (the thesis's model, every reading), ``ladder`` ({rung: {(table, mode,
    metric): value}} of ``claims.LADDER``) and ``physical`` (the multibody cells; none without
    ``multibody``). ``processes`` 0: all in this process; ``store`` keeps them (``RunStore``)."""
    _map = (store or RunStore()).map
    jobs = thesis_model_jobs(tables)
    extra = [(t, ("ftic+dob", fc, None, 0.0 if is_step(t) else None, PERIOD)) for t in tables for fc in CUTOFF_TABLE_HZ]
    jobs += [j for j in extra if j not in jobs]
    runs = _map(thesis_model_run, jobs, processes, "thesis's model", quiet)
    best = {t: best_reading(runs, t) for t in tables}
    ladder_jobs = [(rung, t, m, run_key(m, best[t], is_step(t))) for rung in ("contact", "controller")
                   for t in tables for m in MODES]
    ladder_runs = _map(ladder_run, ladder_jobs, processes, "our choices", quiet)
    physical = _map(physical_run, [(t, m) for t in tables for m in MODES], processes, "multibody", quiet) \
        if multibody else {}
    ladder = {rung: {(t, m, k): ladder_runs[(rung, t, m, run_key(m, best[t], is_step(t)))][(k, "disturbance")]
                     for t in tables for m in MODES for k in ("max_min", "std")} for rung in ("contact", "controller")}
    if physical:
        ladder["physical"] = {(t, m, k): physical[(t, m)][(k, "disturbance")] for t in tables for m in MODES
                              for k in ("max_min", "std")}
    loop_ranges = _map(loop_range_job, [(t, m) for t in tables for m in MODES if m != "ftic+dob+smc"], processes,
                       "bounds", quiet)
    return {"runs": runs, "ladder": ladder, "physical": physical, "loop_ranges": loop_ranges}


def tabulate(done: dict, tables=tuple(TABLES)) -> dict:
    """The rows of the three CSVs from ``run_all``'s runs: ``cells``, ``cutoffs``, ``claims``."""
    runs, ladder, physical = done["runs"], done["ladder"], done["physical"]
    cells = cell_rows(runs, physical, tables, done.get("loop_ranges"))
    return {"runs": runs, "cells": cells, "cutoffs": cutoff_rows(runs, tables), "ladder": ladder,
            "claims": claim_rows(runs, ladder, cells) if tuple(tables) == tuple(TABLES) else []}


def cutoff_rows(runs: dict, tables) -> list:
    """The DOB cells at each cut-off of ``CUTOFF_TABLE_HZ`` under the thesis's model (literal rise),
    with the small-gain test that admits it ((4.35), (4.46), both or neither)."""
    rows = []
    for t in tables:
        scenario = load_scenario(TABLES[t])
        gains = ImpedanceGains.load(scenario.gains)
        for fc in CUTOFF_TABLE_HZ:
            metrics = runs[(t, ("ftic+dob", fc, None, 0.0 if is_step(t) else None, PERIOD))]
            for k in ("max_min", "std"):
                rows.append({"table": t, "metric": k, "cutoff_hz": fc, "thesis": scenario.thesis["ftic+dob"][k],
                             "thesis_model": metrics[(k, "disturbance")], "thesis_model_steady": metrics[(k, "steady")],
                             "admitted_by": loops.admitting_tests(gains, DobConfig(cutoff_hz=fc))})
    return rows


def write_csv(rows: list, path: Path):
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) and math.isfinite(v) else
                                 ("" if isinstance(v, float) else v)) for k, v in row.items()})


def plot_claims(claims: list, path: Path):
    """One panel per cut claim: the cut (%) printed, on the thesis's model and at each rung."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cut_claims = [c for c in claims if c["cut_printed"]]
    labels = ["printed", "thesis_model"] + [rung for rung in LADDER if f"cut_{rung}" in cut_claims[0]]
    names = {"printed": "printed", "thesis_model": "thesis\nmodel", "contact": "our\ncontact",
             "controller": "our\ncontroller", "physical": "multi-\nbody"}
    fig, axes = plt.subplots(1, len(cut_claims), figsize=(2.6 * len(cut_claims), 3.6), sharey=True)
    for ax, claim in zip(axes, cut_claims):
        tables = claim["tables"].split()
        for i, table in enumerate(tables):
            cuts = [float(claim[f"cut_{lab}"].split()[i]) for lab in labels]
            ax.bar([x + 0.8 * i / len(tables) for x in range(len(labels))], cuts, width=0.8 / len(tables),
                   label=f"T. {table}")
        ax.axhline(float(claim["stated"]), color="k", lw=0.8, ls="--")
        ax.set_xticks(range(len(labels)), [names[lab] for lab in labels], fontsize=7)
        ax.set_title(f"{claim['claim']}: {claim['verdict']}", fontsize=8)
        ax.legend(fontsize=6)
    axes[0].set_ylabel("cut (%)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(result: dict, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result["cells"], out / "reproduction.csv")
    write_csv(result["cutoffs"], out / "cutoffs.csv")
    if result["claims"]:
        write_csv(result["claims"], out / "claims.csv")
        plot_claims(result["claims"], out / "claims.png")


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.3g}"
    return str(v)


def _table(rows: list, columns: list, headers: list) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(_fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def summary(result: dict) -> str:
    """The console's summary: each cell's verdict count and each claim's verdict."""
    counts = {}
    for row in result["cells"]:
        counts[row["verdict"]] = counts.get(row["verdict"], 0) + 1
    text = "cells: " + ", ".join(f"{n} {v}" for v, n in sorted(counts.items()))
    for claim in result["claims"]:
        text += f"\n  {claim['verdict']:<11} {claim['text']}"
    return text


def stiff_wall_certificate() -> dict:
    """The 0.1 Hz, 30 mm FTIC cell's steady max-min over every wall stiffness (0.01-1000x) and damping
    whose loop is stable (``analysis.cell_bounds.sine_cell_bound``)."""
    from ..analysis.cell_bounds import sine_cell_bound
    return sine_cell_bound(ImpedanceGains.load("thesis-sim"), None, 0.030, 0.1)


def write_page(result: dict, path: Path):
    """The page at ``path``, and its figure beside it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page(result))
    if result["claims"]:
        plot_claims(result["claims"], path.with_name(PAGE_FIGURE))


def page(result: dict) -> str:
    """docs/reproduction.md: the two models, the readings, each claim's and each cell's verdict."""
    from .readings import CUTOFFS_HZ, FINE_CUTOFFS_HZ, FINE_PERIOD, FINE_SWITCHING_GAINS, RISE_TIMES, SWITCHING_GAINS
    best = {t: best_reading(result["runs"], t) for t in {r["table"] for r in result["cells"]}}
    certificate = stiff_wall_certificate()
    parts = [
        "# Reproducing Chapter 5",
        "",
        "<!-- written by `ropeclean reproduce --doc docs/reproduction.md`; edit the generator "
        "(ropeclean_drake/reproduction/document.py), not this page -->",
        "",
        "This page is the output of `ropeclean reproduce --out results/reproduce --doc docs/reproduction.md "
        "--readme README.md` "
        "(about half an hour on 2 cores). It answers two questions, in this order: what does the thesis's *own* "
        "model give for the simulation tables of Sec. 5.2, and what changes under *our* physical model? "
        "A thesis claim is called refuted only where it fails under its own model at every reading its text "
        "allows. The bench experiments (Tables 5.10-5.12) are the subject of `ropeclean calibrate` "
        "([calibration](calibration.md)); `make demo` runs every scenario on the multibody station "
        "(`results/compare.csv`).",
        "",
        "## The two models",
        "",
        "- **The thesis's model** (`contact.disturbance: plant-input` on the linear station): the wall's "
        "displacement w is added at the plant's input, F = Pn (u_t + w), Eq. (4.18)-(4.21) and Fig. 4.20, with "
        "Pn of (4.23); no sensor noise. The brush of Tables 5.6-5.8 is a 3 mm sine at 100 rpm, added the same way. "
        "Its SMC is the thesis's law as written (`smc.kind: thesis`): the sign law u_sw = Ks sign(s_{k-1}) of "
        "(4.63) with the equivalent control (4.62), s/S slip corrected.",
        "- **Our model**: the wall pushes the pads through the contact's spring and damper onto the yielding "
        "servos (`contact.disturbance: wall-push`), steps rise over 20 ms, and our SMC is this project's design "
        "(a boundary layer whose constants follow the rule in [controllers](controllers.md)) at the cut-off the "
        "whole-loop test (4.46) certifies (1.3 Hz); then the multibody station (Hunt-Crossley contact, the links' "
        "dynamics), as `compare` runs it.",
        "",
        "## Readings",
        "",
        "What the text leaves free, and the values tried: the sampling period T "
        f"({PERIOD * 1e3:g} ms; {FINE_PERIOD * 1e3:g} ms on part of the grid: cut-offs "
        f"{', '.join(f'{f:g}' for f in FINE_CUTOFFS_HZ)} Hz, "
        f"Ks {', '.join(f'{k * 1e3:g}' for k in FINE_SWITCHING_GAINS)} "
        "mm; the sign law's chatter grows with T), the Q-filter's cut-off "
        f"({', '.join(f'{f:g}' for f in CUTOFFS_HZ)} Hz: the text calls 1 to 2 Hz stable; `cutoffs.csv` says which "
        "small-gain test admits each), the SMC's switching gain "
        f"({', '.join(f'{k * 1e3:g}' for k in SWITCHING_GAINS)} mm, c = 1, K2 = c T: the thesis states none), "
        f"the step's rise ({', '.join('ideal' if r == 0 else f'{r * 1e3:g} ms' for r in RISE_TIMES)}) and the "
        "window (from the disturbance's start, or whole periods of a sine after the transient). The *literal* "
        f"reading (column `thesis_model`) is {LITERAL.label(True)}. The *best* reading is the one per table, "
        "the same for its three modes and two metrics, whose six cells fit the printed ones best (least "
        "squares of the log ratios); a reading chosen cell by cell would be a fit, not a reproduction:",
        "",
        _table([{"table": t, "reading": best[t].label(is_step(t))} for t in sorted(best)], ["table", "reading"],
               ["table", "best reading"]),
        "",
        "## The claims of Sec. 5.2",
        "",
        "Each cut (%) as printed, on the thesis's model at the best reading, and with our choices applied one "
        "at a time (columns *our contact*, *our controller*, *multibody*: the ladder of "
        "`reproduction.claims.LADDER`). Verdicts: `reproduced` (holds as stated), `pattern` (ranking holds, "
        "cuts within 15 points of the printed), `unreachable` (a cell it rests on is outside what the set-up "
        "can reach), `physics` (holds under the thesis's model, changes under ours: the cause is the first of our "
        "choices under which it fails; `claims.png` shows each rung), `refuted` (fails under the thesis's model at "
        "every reading).",
        "",
        _table(result["claims"], ["text", "tables", "cut_printed", "cut_thesis_model", "cut_contact",
                                  "cut_controller", "cut_physical", "verdict", "cause"],
               ["claim", "tables", "printed", "thesis model", "our contact", "our controller", "multibody",
                "verdict", "cause / note"]) if result["claims"] else "(run with every table for the claims)",
        "",
        f"![the claims' cuts along the ladder]({PAGE_FIGURE})" if result["claims"] else "",
        "",
        "## Every cell",
        "",
        "Max-min and STD in N. `bound` is the range the stated set-up reaches: for FTIC and FTIC+DOB the linear "
        "loop of the thesis's model (`analysis.cell_bounds.plant_input_loop`) over the plant band of (4.23) "
        "(b1 0-2x, a0 +-2 %), every cut-off, rise and window, and a delay of 0 or the station's 4.5 ms, joined "
        "with the station's runs (a certificate from the loop, on a grid); with the sign law, the station's "
        "runs of every reading at Pn (sampled). Verdict: `reproduced` (best within 30 %), `differs` (inside the "
        "bound, the table's reading misses by more), `unreachable` (outside the bound).",
        "",
        _table(result["cells"], ["table", "mode", "metric", "thesis", "thesis_model", "best", "thesis_model_steady",
                                 "best_steady", "physical", "bound_lo", "bound_hi", "bound_kind", "verdict"],
               ["table", "mode", "metric", "thesis", "thesis model", "best", "thesis model, steady",
                "best, steady", "multibody", "bound lo", "bound hi", "bound", "verdict"]),
        "",
        "**The 0.1 Hz FTIC cell over every wall.** Beyond the band, over wall stiffnesses 0.01-1000x the "
        "identified one and dampings 0-2x whose loop is stable, the steady max-min of the 0.1 Hz, 30 mm FTIC "
        f"cell is at most {certificate['sup']:.1f} N (a stiff wall tends to 2A/|C'(jw)| = "
        f"{certificate['stiff_limit']:.1f} N, the error the impedance law itself asks for): the printed 37.66 N "
        "is out of reach of any wall (`analysis.cell_bounds.sine_cell_bound`).",
        "",
        "## The DOB cells per cut-off",
        "",
        "Under the thesis's model (literal rise), from the disturbance and in the steady state; `admitted by` "
        "is the small-gain test that admits the cut-off: the thesis's (4.35), our whole-loop (4.46), both or "
        "neither (`model.loops.admitting_tests`).",
        "",
        _table(result["cutoffs"], ["table", "metric", "cutoff_hz", "thesis", "thesis_model", "thesis_model_steady",
                                   "admitted_by"],
               ["table", "metric", "cut-off (Hz)", "thesis", "thesis model", "steady", "admitted by"]),
        "",
    ]
    return "\n".join(parts)


README_BEGIN, README_END = "<!-- claims: written by `ropeclean reproduce --readme README.md` -->", "<!-- claims end -->"


def readme_block(claims: list) -> str:
    """The claims' verdicts in brief, for the README."""
    lines = [README_BEGIN, "", "| claim of Sec. 5.2 | verdict |", "|---|---|"]
    def verdict(claim):   # a physics verdict names its cause ("our contact", ...)
        return claim["verdict"] + (f" ({claim['cause'].split(':')[0]})" if claim["verdict"] == "physics" else "")

    lines += [f"| {c['text']} | {verdict(c)} |" for c in claims]
    return "\n".join(lines + ["", README_END])


def update_readme(path: Path, claims: list):
    """Replace the block between ``README_BEGIN`` and ``README_END`` in ``path`` by ``readme_block``."""
    replace_block(path, README_BEGIN, README_END, readme_block(claims))
