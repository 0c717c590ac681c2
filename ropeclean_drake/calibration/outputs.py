"""What ``ropeclean calibrate`` writes: ``calibration.csv`` (one row per cell:
scenario, mode, metric, thesis, ours, role), ``parameters.csv`` (each fitted unknown with its bounds,
1-sigma interval, whether the data pin it and whether it sits on a bound), ``brush_shares.csv``
(the brush's share of each bench FTIC reading, ours against the thesis's bound), ``calibration.png``
(ours against the thesis's, fitted and predicted cells apart), and the summary it prints: the
fitted cells' worst error, the predicted cells' median error, and each claim's cut."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..textblock import block_text, replace_block
from .cells import CLAIM_TOLERANCE, CLAIMS, thesis_brush_share_bounds


def errors(cells, ours: dict, role: str) -> np.ndarray:
    """|ours / thesis - 1| of the cells of ``role``."""
    return np.array([abs(ours[c.key] / c.thesis - 1.0) for c in cells if c.role == role])


def claim_rows(cells, ours: dict) -> list[dict]:
    """Each claim: the thesis's cut (from its own cells), ours, and whether ours is within
    ``CLAIM_TOLERANCE`` points of it."""
    thesis = {c.key: c.thesis for c in cells}
    rows = []
    for claim in CLAIMS:
        theirs, mine = claim.cut(thesis), claim.cut(ours)
        rows.append({"claim": claim.name, "thesis_percent": theirs, "ours_percent": mine,
                     "reproduced": abs(mine - theirs) <= CLAIM_TOLERANCE})
    return rows


def parameter_rows(result: dict) -> list[dict]:
    """One row per fitted unknown of the kept gains (and the step): value, bounds, 1-sigma interval."""
    rows = []
    for group, unknowns in result["kept"].values():
        for u in unknowns:
            v, s = group["theta"][u.name], group["std"][u.name]
            lo, hi = (v * math.exp(-s), v * math.exp(s)) if u.log else (v - s, v + s)
            rows.append({"name": u.name, "value": v, "unit": u.unit, "low_bound": u.low, "high_bound": u.high,
                         # the 1-sigma interval within the bounds (an unpinned unknown's spans them);
                         # sigma_fitted is the raw standard deviation in the fitted coordinate (log for a scale)
                         "sigma_low": max(lo, u.low), "sigma_high": min(hi, u.high), "sigma_fitted": s,
                         "pinned": group["pinned"][u.name], "at_bound": group["at_bound"][u.name]})
    return rows


def brush_share_rows(shares: dict) -> list[dict]:
    """Per bench sine: the brush's share of our FTIC reading's variance (``fit.brush_shares``) and the
    largest share the thesis's own FTIC+DOB cell allows (``cells.thesis_brush_share_bounds``)."""
    bounds = thesis_brush_share_bounds()
    return [{"scenario": s, "ours": v, "thesis_bound": bounds[s], "within": v <= bounds[s]} for s, v in shares.items()]


def cell_rows(cells, ours: dict) -> list[dict]:
    return [{"scenario": c.scenario, "mode": c.mode, "metric": c.metric, "thesis": c.thesis,
             "ours": ours[c.key], "role": c.role} for c in cells]


def plot(cells, ours: dict, path: Path, title: str):
    """Ours against the thesis's, log-log, the 1:1 line with +-10 % and +-30 % bands."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6))
    values = [v for c in cells for v in (c.thesis, ours[c.key]) if v > 0]
    span = np.array([min(values) / 1.5, max(values) * 1.5])
    ax.plot(span, span, "k-", lw=1)
    for band, alpha in ((0.1, 0.25), (0.3, 0.12)):
        ax.fill_between(span, span * (1 - band), span * (1 + band), color="tab:green", alpha=alpha, lw=0,
                        label=f"within {band:.0%}")
    for role, marker, color in (("fit", "o", "tab:blue"), ("predict", "s", "tab:orange")):
        mine = [c for c in cells if c.role == role]
        ax.scatter([c.thesis for c in mine], [ours[c.key] for c in mine], marker=marker, color=color,
                   label=f"{role}ted ({len(mine)})" if role == "fit" else f"predicted ({len(mine)})", zorder=3)
    ax.set(xscale="log", yscale="log", xlim=span, ylim=span, xlabel="thesis (N)", ylabel="ours, calibrated (N)",
           title=title)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


DOC_START = "<!-- calibration: written by `ropeclean calibrate --doc` -->"
DOC_END = "<!-- calibration end -->"


def doc_block(command: str, plant: str, result: dict, cells, ours: dict, params: list, shares: list) -> str:
    """The results of a calibration as Markdown: the bench gains kept and each candidate's cost, every
    cell (fitted and predicted), every unknown, the errors' summary and the brush's shares."""
    costs = ", ".join(f"{g} {c:.3f}" for g, c in result["costs"].items())
    lines = [DOC_START, "", f"**Result, {plant} station** (`{command}`). The cells fit best with "
             f"**{result['gains']}** gains (the cost per candidate: {costs}).", "",
             "| scenario | mode | role | max−min thesis | ours | STD thesis | ours | error (max−min / STD) |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    by_key = {c.key: c for c in cells}
    for scenario, mode in dict.fromkeys((c.scenario, c.mode) for c in cells):
        mm, sd = by_key[(scenario, mode, "max_min")], by_key[(scenario, mode, "std")]
        e = [100 * (ours[c.key] / c.thesis - 1) for c in (mm, sd)]
        lines.append(f"| {scenario} | {mode} | {mm.role} | {mm.thesis:.2f} | {ours[mm.key]:.2f} | {sd.thesis:.2f} | "
                     f"{ours[sd.key]:.2f} | {e[0]:+.0f} % / {e[1]:+.0f} % |")
    lines += ["", "| unknown | value | 1σ (within bounds) | bounds | pinned | on a bound |", "|---|---:|---|---|---|---|"]
    for p in params:
        lines.append(f"| {p['name']} ({p['unit']}) | {p['value']:.3g} | {p['sigma_low']:.3g}–{p['sigma_high']:.3g} | "
                     f"{p['low_bound']:g}–{p['high_bound']:g} | {p['pinned']} | {p['at_bound']} |")
    fit, pred = errors(cells, ours, "fit"), errors(cells, ours, "predict")
    lines += ["", f"Fitted cells: {int(np.sum(fit <= 0.10))} of {fit.size} within 10 %, worst {100 * fit.max():.1f} %. "
              f"Predicted cells: median error {100 * np.median(pred):.0f} % over {pred.size}.", "",
              "| bench sine | brush's share of the FTIC reading's variance, ours | most the thesis's FTIC+DOB cell allows |",
              "|---|---:|---:|"]
    lines += [f"| {r['scenario']} | {100 * r['ours']:.1f} % | {100 * r['thesis_bound']:.1f} % |" for r in shares]
    return "\n".join(lines + ["", DOC_END])


def check_doc(path) -> str:
    """The page's text, if it has a calibration block to write (``DOC_START`` ... ``DOC_END``)."""
    return block_text(path, DOC_START, DOC_END, "calibration")


def write_doc(path, block: str) -> None:
    """Put ``block`` in place of the page's calibration block (the rest of the page is left as it
    is); a page without the markers is refused."""
    replace_block(path, DOC_START, DOC_END, block, "calibration")
