"""Taguchi analysis of the cleaning conditions, thesis Sec. 2.3 (Table 2.1, 2.2, Fig. 2.10).

L9(3^4) orthogonal array (pyDOE3) with factors A (brush speed), B (contact force), C (glass
speed); the larger-the-better S/N ratio S/N = -10 log10((1/n) sum 1/y^2). Eq. (2.1) as printed
omits the 1/n; Table 2.2's values use it (the printed form is 10 log10(10) = 10 dB lower for
n = 10). Level means, the optimum and each factor's share of the variation (ANOVA on the S/N).
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
from pyDOE3.doe_taguchi import TaguchiObjective, compute_snr, get_orthogonal_array

from ..config import ConfigError

TABLE_2_2 = Path(__file__).resolve().parent.parent / "data" / "taguchi_table_2_2.csv"
FACTORS = {"A": ("brush speed", "rpm", (100, 200, 300)),
           "B": ("contact force", "N", (20, 30, 40)),
           "C": ("glass speed", "m/s", (0.1, 0.13, 0.16))}
THESIS_OPTIMUM = {"A": 3, "B": 3, "C": 1}   # Sec. 2.3-2.4: 300 rpm, 30-40 N (B2 ~ B3), 0.1 m/s


def l9_array() -> np.ndarray:
    """The L9(3^4) array with levels 1..3 (rows = runs, columns = A, B, C, D)."""
    return get_orthogonal_array("L9(3^4)") + 1


def sn_larger_better(y) -> float:
    """-10 log10(mean(1/y^2)), the form Table 2.2's values use."""
    y = np.asarray(y, float)
    if y.size == 0 or np.any(~np.isfinite(y)) or np.any(y <= 0):
        raise ValueError(f"S/N needs positive, finite responses; got {y}")
    return float(compute_snr(y, TaguchiObjective.LARGER_IS_BETTER))


def sn_as_printed(y) -> float:
    """Eq. (2.1) exactly as printed: -10 log10(sum 1/y^2), without the 1/n."""
    y = np.asarray(y, float)
    return float(-10 * np.log10(np.sum(1.0 / y ** 2)))


@dataclasses.dataclass
class Run:
    run: int
    levels: dict          # factor -> level (1..3)
    responses: np.ndarray  # light transmissivity after cleaning (%)
    sn_printed: float


def load_runs(path=TABLE_2_2) -> list[Run]:
    """Runs from a CSV with columns run, A, B, C, after_1, after_2 (and optionally sn_printed)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"Taguchi data {str(path)!r} does not exist")
    lines = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    reader = csv.DictReader(lines)
    need = ["run", "A", "B", "C", "after_1", "after_2"]
    missing = [c for c in need if c not in (reader.fieldnames or [])]
    if missing:
        raise ConfigError(f"{path.name}: missing column(s) {missing}")
    runs: dict[int, Run] = {}
    for i, row in enumerate(reader, start=2):
        try:
            k = int(row["run"])
            levels = {f: int(row[f]) for f in "ABC"}
            values = [float(row["after_1"]), float(row["after_2"])]
            sn = float(row["sn_printed"]) if row.get("sn_printed") not in (None, "") else float("nan")
        except ValueError as err:
            raise ConfigError(f"{path.name}: bad value on line {i}: {err}") from err
        if any(level not in (1, 2, 3) for level in levels.values()):
            raise ConfigError(f"{path.name}: line {i}: levels must be 1, 2 or 3, got {levels}")
        if k not in runs:
            runs[k] = Run(k, levels, np.array(values), sn)
        else:
            runs[k].responses = np.concatenate([runs[k].responses, values])
    return [runs[k] for k in sorted(runs)]


def analyse(runs: list[Run], complete_size: int = 10) -> dict:
    """S/N per run, level means, optimum and factor shares (%) of the S/N's sum of squares."""
    sn = np.array([sn_larger_better(r.responses) for r in runs])
    table = []
    for r, s in zip(runs, sn):
        table.append({"run": r.run, **r.levels, "n": int(r.responses.size), "sn": float(s),
                      "sn_printed": r.sn_printed, "sn_eq_2_1_as_printed": sn_as_printed(r.responses),
                      "complete": r.responses.size == complete_size})
    grand = float(sn.mean())
    means, shares, ss = {}, {}, {}
    for f in "ABC":
        levels = np.array([r.levels[f] for r in runs])
        means[f] = {lvl: float(sn[levels == lvl].mean()) for lvl in (1, 2, 3) if np.any(levels == lvl)}
        ss[f] = float(sum(np.sum(levels == lvl) * (m - grand) ** 2 for lvl, m in means[f].items()))
    total = float(np.sum((sn - grand) ** 2))
    for f in "ABC":
        shares[f] = 100 * ss[f] / total if total > 0 else float("nan")
    shares["error"] = 100 - sum(shares[f] for f in "ABC")
    optimum = {f: max(means[f], key=means[f].get) for f in "ABC"}
    printed = np.array([r.sn_printed for r in runs])
    means_printed = {f: {lvl: float(np.mean([p for r, p in zip(runs, printed) if r.levels[f] == lvl]))
                         for lvl in (1, 2, 3)} for f in "ABC"} if np.all(np.isfinite(printed)) else None
    optimum_printed = {f: max(m, key=m.get) for f, m in means_printed.items()} if means_printed else None
    return {"runs": table, "grand_mean": grand, "level_means": means, "optimum": optimum,
            "level_means_printed": means_printed, "optimum_printed": optimum_printed,
            "shares_percent": shares, "thesis_optimum": THESIS_OPTIMUM}
