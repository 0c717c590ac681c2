"""The claims of Sec. 5.2, each with one verdict.

A claim is a cut (%, of a metric, of one mode against another) over one or more tables, or the
ranking of the three modes. Its verdict, first under the thesis's model:

- ``reproduced``: it holds as the text states it ("more than N %": the cut above N; "by N %",
  "only N %": the cut within 5 points of N) in every table, at each table's best reading;
- ``pattern``: in every table either that, or the cut is positive and within 15 points of the
  table's printed cut;
- ``unreachable``: it fails at every reading and a cell it rests on is outside its bound;
- ``refuted``: it fails at every reading its text allows, with every cell within reach;

and then, for a claim that holds under the thesis's model, our choices one at a time (the
``LADDER``): ``physics`` names the first under which it stops holding. A claim that holds only at
a finer sampling period than the stations' 1 ms is ``physics`` too, its cause ``SAMPLING``.
"""

from __future__ import annotations

import dataclasses

from .readings import MODES, PERIOD, TABLES, printed_values, readings
from .cells import best_reading, is_step, value

ABOUT_POINTS = 5.0
PATTERN_POINTS = 15.0

# our choices, applied one after the other from the thesis's model (best reading) to the physical run
LADDER = {
    "contact": "our contact: the wall pushes the pads through the contact's spring and damper onto the "
               "yielding servos (linear station, steps rising over 20 ms), the thesis's controller as read",
    "controller": "our controller: this project's SMC (boundary layer, constants by its rule) and the "
                  "certified 1.3 Hz cut-off, on the linear station as `compare --plant linear` runs it "
                  "(load-cell noise 0.05 N, kinematics linearised at the start pose)",
    "physical": "our plant: the multibody station (Hunt-Crossley contact, the links' dynamics), as `compare` runs it",
}


SAMPLING = (f"our sampling period: at T = {PERIOD * 1e3:g} ms, the stations' and the bench's, the sign law "
            "chatters through the loop's delay; it holds only at a finer period")


@dataclasses.dataclass(frozen=True)
class Claim:
    """``text`` as Sec. 5.2 states it; the cut of ``metric`` by ``mode`` against ``base`` over
    ``tables``, stated as ``relation`` (``more``: more than ``stated`` %; ``about``: ``stated`` %;
    ``ranking``: STD falls FTIC > +DOB > +DOB+SMC)."""
    name: str
    text: str
    tables: tuple
    metric: str = "std"
    base: str = "ftic"
    mode: str = "ftic+dob"
    stated: float = 0.0
    relation: str = "more"


CLAIMS = (
    Claim("dob_0.1hz_std", "the DOB removes more than 80 % of the 0.1 Hz disturbance (STD)", ("5.3",), stated=80.0),
    Claim("dob_0.1hz_max_min", "the DOB removes more than 80 % of the 0.1 Hz disturbance (max-min)", ("5.3",),
          metric="max_min", stated=80.0),
    Claim("smc_step", "on the step the SMC is better than the DOB alone by 60 % (STD)", ("5.2",),
          base="ftic+dob", mode="ftic+dob+smc", stated=60.0, relation="about"),
    Claim("smc_0.4hz", "on the 0.4 Hz sine the SMC is better than the DOB alone by 60 % (STD)", ("5.4",),
          base="ftic+dob", mode="ftic+dob+smc", stated=60.0, relation="about"),
    Claim("dob_brush_sines", "with the brush, the DOB cuts the STD of the 0.1 and 0.4 Hz sines by more than 60 %",
          ("5.7", "5.8"), stated=60.0),
    Claim("dob_brush_step", "with the brush, the DOB cuts the step's STD by only 10 %", ("5.6",), stated=10.0,
          relation="about"),
    Claim("smc_brush", "with the brush, the SMC is more than 60 % better than the DOB (STD)", ("5.6", "5.7", "5.8"),
          base="ftic+dob", mode="ftic+dob+smc", stated=60.0),
    Claim("ranking", "the STD falls FTIC > FTIC+DOB > FTIC+DOB+SMC in every simulated table", tuple(TABLES),
          relation="ranking"),
)


def cut(values: dict, table: str, claim: Claim) -> float:
    """The cut (%) of ``claim.metric`` by ``claim.mode`` against ``claim.base`` in ``table``;
    ``values`` maps (table, mode, metric) to a value."""
    return 100.0 * (1.0 - values[(table, claim.mode, claim.metric)] / values[(table, claim.base, claim.metric)])


ORDER = ("fails", "pattern", "reproduced")


def table_status(claim: Claim, values: dict, table: str) -> str:
    """``reproduced``, ``pattern`` or ``fails`` of ``claim`` in one table (module docstring)."""
    if claim.relation == "ranking":
        v = [values[(table, m, "std")] for m in MODES]
        return "reproduced" if v[0] > v[1] > v[2] else "fails"
    c = cut(values, table, claim)
    if (claim.relation == "more" and c > claim.stated) or \
            (claim.relation == "about" and abs(c - claim.stated) <= ABOUT_POINTS):
        return "reproduced"
    if c > 0 and abs(c - cut(printed_values(), table, claim)) <= PATTERN_POINTS:
        return "pattern"
    return "fails"


def status(claim: Claim, values: dict) -> str:
    """The weakest ``table_status`` over the claim's tables."""
    return min((table_status(claim, values, t) for t in claim.tables), key=ORDER.index)


def reading_values(runs: dict, choice: dict) -> dict:
    """(table, mode, metric) -> value on the thesis's model at the reading ``choice[table]``."""
    return {(t, m, k): value(runs, t, m, k, r) for t, r in choice.items() for m in MODES for k in ("max_min", "std")}


def claim_rows(runs: dict, ladder: dict, cells: list) -> list:
    """One row per claim: its cuts (printed, thesis's model at the best reading, each rung of the
    ladder), the verdict and its cause. ``ladder`` maps a rung of ``LADDER`` to
    {(table, mode, metric): value}; ``cells`` are the rows of ``cells.cell_rows``."""
    best = {t: best_reading(runs, t) for t in TABLES}
    printed = printed_values()
    unreachable = {(r["table"], r["mode"], r["metric"]): (r["bound_lo"], r["bound_hi"]) for r in cells
                   if r["verdict"] == "unreachable"}
    rows = []
    for claim in CLAIMS:
        at = {t: best[t] for t in claim.tables}
        state = status(claim, reading_values(runs, at))
        note = ""
        if state == "fails":   # any other reading the text allows, table by table
            for t in claim.tables:
                for r in sorted(readings(is_step(t)), key=lambda r: r != best[t]):
                    if table_status(claim, reading_values(runs, {t: r}), t) != "fails":
                        at[t] = r
                        break
            state = status(claim, reading_values(runs, at))
            if state != "fails":
                note = "only at another reading: " + "; ".join(f"{t}: {at[t].label(is_step(t))}" for t in claim.tables)
        verdict, cause = state, ""
        if state == "fails":   # the cells, in the tables where it fails, that no reading reaches
            failing = [t for t in claim.tables if table_status(claim, reading_values(runs, {t: at[t]}), t) == "fails"]
            modes = (claim.base, claim.mode) if claim.relation != "ranking" else MODES
            cells_out = {key: b for key, b in unreachable.items() if key[0] in failing and key[1] in modes
                         and key[2] == claim.metric}
            verdict = "unreachable" if cells_out else "refuted"
            if cells_out:
                cause = "; ".join(f"Table {k[0]} {k[1]} {k[2]}: bound {lo:.3g}-{hi:.3g}, printed {printed[k]:.3g}"
                                  for k, (lo, hi) in cells_out.items())
        elif note:   # it fails at the best readings, which the ladder starts from
            if any(at[t].period != best[t].period == PERIOD for t in claim.tables):
                verdict, cause = "physics", SAMPLING
        else:
            for rung, description in LADDER.items():
                if rung in ladder and status(claim, ladder[rung]) == "fails":
                    verdict, cause = "physics", description
                    break
        row = {"claim": claim.name, "text": claim.text, "tables": " ".join(claim.tables), "metric": claim.metric,
               "stated": claim.stated if claim.relation != "ranking" else "",
               "verdict": verdict, "cause": "; ".join(filter(None, (cause, note)))}
        for label, values in [("printed", printed), ("thesis_model", reading_values(runs, at))] + \
                [(rung, ladder[rung]) for rung in LADDER if rung in ladder]:
            row[f"cut_{label}"] = "" if claim.relation == "ranking" else \
                " ".join(f"{cut(values, t, claim):.0f}" for t in claim.tables)
        rows.append(row)
    return rows
