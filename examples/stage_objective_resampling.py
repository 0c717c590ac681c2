"""How often the stage search's objective ranks two designs as a large Monte-Carlo run does.

Give two `ropeclean montecarlo` CSVs of the same draws (same scenario, seed and count; the brushed
0.4 Hz sine, both DOB modes) for two designs A and B. The script resamples the draws as the stage
search samples them (``stage_search.stratified_sample``: the ``--stress`` harshest by brush
severity of a pool of ``--pool``, weight 1 / pool each, and ``--draws`` random draws below them),
scores both designs on each resample with a per-case statistic, and prints how often A's objective
is below B's, and the full-run values (unweighted, all draws).

Statistics: the stage search's objective, (weighted p50 + p95) / 2 (``stage_search.objective``),
and the p95 alone (its objective before 2026-12-18). Each is scaled per mode by --scale (the
thesis-tuned gains' p95 over the same draws), as the search scales by the thesis-tuned gains'
p95 on its sample.

    python examples/stage_objective_resampling.py A.csv B.csv --scale 85.6 76.3
"""

import argparse
import csv

import numpy as np

from ropeclean_drake.montecarlo.sample import TUNE_MODES, brush_severity
from ropeclean_drake.montecarlo.stage_search import CaseScore, objective, stratum_weights, weighted_percentile


def read(path) -> dict:
    """{mode: (stds ordered by draw index, severities)} of a montecarlo.csv."""
    out = {}
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f)]
    for mode in TUNE_MODES:
        mine = sorted((r for r in rows if r["mode"] == mode), key=lambda r: int(r["index"]))
        if not mine:
            raise SystemExit(f"{path}: no rows of mode {mode}")
        stds = np.array([float(r["std"]) if not r["error"] else np.inf for r in mine])
        severity = np.array([brush_severity({k: float(r[k]) for k in ("ke_scale", "brush_amplitude_scale",
                                                                       "brush_rpm")}, True) for r in mine])
        out[mode] = (stds, severity)
    return out


def scores(table, sel, weights) -> dict:
    return {("s", m): CaseScore(weighted_percentile(table[m][0][sel], weights, 95),
                                weighted_percentile(table[m][0][sel], weights, 50), 0) for m in TUNE_MODES}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--scale", type=float, nargs=2, required=True, metavar=("DOB", "DOB_SMC"),
                   help="per-mode scale (N): the thesis-tuned gains' p95 over the same draws")
    p.add_argument("--draws", type=int, nargs="+", default=[32, 64, 128], help="random draws (default 32 64 128)")
    p.add_argument("--stress", type=int, default=12)
    p.add_argument("--pool", type=int, default=200)
    p.add_argument("--resamples", type=int, default=400)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    a, b = read(args.a), read(args.b)
    n = len(a[TUNE_MODES[0]][0])
    if any(len(t[m][0]) != n for t in (a, b) for m in TUNE_MODES) or \
            not np.array_equal(a[TUNE_MODES[0]][1], b[TUNE_MODES[0]][1]):
        raise SystemExit("the two CSVs must hold the same draws (same scenario, seed and count)")
    if not args.stress < args.pool <= n or not all(0 < d <= n for d in args.draws):
        raise SystemExit(f"need --stress < --pool <= {n} draws, and 0 < --draws <= {n}")
    severity = a[TUNE_MODES[0]][1]
    scale = {("s", m): CaseScore(s, s, 0) for m, s in zip(TUNE_MODES, args.scale)}
    statistics = {"(p50 + p95) / 2 (the objective)": lambda sc: objective(sc, scale),
                  "p95 alone": lambda sc: float(np.mean([sc[k].p95 / scale[k].p95 for k in scale]))}
    print(f"A = {args.a}\nB = {args.b}\n{n} draws each")
    whole = np.arange(n)
    for name, f in statistics.items():
        fa, fb = f(scores(a, whole, np.ones(n))), f(scores(b, whole, np.ones(n)))
        print(f"all draws, {name}: A {fa:.4f}, B {fb:.4f}")
    rng = np.random.default_rng(args.seed)
    for draws in args.draws:
        wins = dict.fromkeys(statistics, 0)
        for _ in range(args.resamples):
            pool = rng.choice(n, args.pool, replace=False)
            top = pool[np.argsort(-severity[pool])[:args.stress]]
            drawn = rng.choice(n, draws, replace=False)
            rest = drawn[severity[drawn] < severity[top].min()]
            sel = np.concatenate([top, rest])
            weights = np.array(stratum_weights(len(top), len(rest), args.pool))
            sa, sb = scores(a, sel, weights), scores(b, sel, weights)
            for name, f in statistics.items():
                wins[name] += f(sa) < f(sb)
        print(f"{draws} random draws, {args.resamples} resamples: A ranked below B in " +
              ", ".join(f"{100 * w / args.resamples:.0f} % by {name}" for name, w in wins.items()))


if __name__ == "__main__":
    main()
