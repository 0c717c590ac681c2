"""The batched engine against the Drake engine, in one run.

1. A ``--samples``-draw linear Monte-Carlo (``--scenario``, ``--mode``) on a LocalCluster of 2
   workers with each engine, cluster start-up included: draws per second and their ratio
   (targets: the batched run under 20 s for 1000 draws, or at least 30x the Drake engine's draws
   per second). The Drake engine runs ``--drake-samples`` of the same draws (default: as many, the
   same p50/p95 within 1e-6 relative then checked; fewer give its draws per second only).
2. Scaling: draws per second of one batch in this process at N = 10, 100, 1000, 10,000 draws
   (``--sizes``), from ``--steps`` steps of the scenario (a step costs about the same all along it,
   and a draw's set-up is part of the cost), supervised (the Monte-Carlo's and the tuner's) and
   unsupervised (a calibration's), both on the fused loop.
3. Chunks: the batched Monte-Carlo of part 1 with ``--chunks`` draws per task.

A draw of the Drake engine costs 1.25-2.1 s of a worker here; 1000 of them take about 12 minutes on
2 cores: ``--drake-samples 40`` gives the ratio in a minute.
"""

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from ropeclean_drake.montecarlo import run_montecarlo, summarise, tasks  # noqa: E402
from ropeclean_drake.montecarlo.batched_loop import BatchedLoop  # noqa: E402
from ropeclean_drake.montecarlo.distributions import draw, load_distributions  # noqa: E402
from ropeclean_drake.scenarios import load_scenario, run_config  # noqa: E402


def timed_montecarlo(scenario, mode, samples, engine, indices=None):
    start = time.perf_counter()
    rows = run_montecarlo(scenario, [mode], samples, seed=0, plant="linear", workers=2, progress=False,
                          engine=engine, indices=indices)
    return rows, time.perf_counter() - start


def batch_of(scenario, mode, count, steps, supervised=True):
    """A BatchedLoop of ``count`` draws of ``scenario``, cut to ``steps`` control periods."""
    import dataclasses
    sc = load_scenario(scenario)
    duration = steps * 1e-3
    runs = []
    for i in range(count):
        params = draw(load_distributions("default"), 0, i, sc.brush if sc.brush != "none" else None)
        drawn, station = tasks.run_arguments(sc, params, "linear")
        drawn = dataclasses.replace(drawn, duration=duration, window=(0.0, duration))
        runs.append(run_config(drawn, mode, "linear", {"allow_unstable_gains": True}, station, supervised))
    return BatchedLoop(runs)


def montecarlo_part(args, drake_samples) -> list:
    """Part 1: both engines' Monte-Carlo on 2 workers; returns the batched rows."""
    rows, batched_time = timed_montecarlo(args.scenario, args.mode, args.samples, "batched")
    print(f"batched: {args.samples} draws of {args.scenario} ({args.mode}) on 2 workers in {batched_time:.1f} s, "
          f"cluster start-up included: {args.samples / batched_time:.1f} draws/s (target < 20 s for 1000)", flush=True)
    drake_rows, drake_time = timed_montecarlo(args.scenario, args.mode, drake_samples, "drake")
    ratio = (args.samples / batched_time) / (drake_samples / drake_time)
    print(f"drake:   {drake_samples} draws in {drake_time:.1f} s: {drake_samples / drake_time:.2f} draws/s; "
          f"batched / drake = {ratio:.1f}x (target >= 30x)", flush=True)
    mine = summarise(rows[:drake_samples])[args.mode]
    theirs = summarise(drake_rows)[args.mode]
    worst = max(abs(mine[k] - theirs[k]) / abs(theirs[k]) for k in ("p50", "p95"))
    print(f"same {drake_samples} draws: p50 {mine['p50']:.6f} / {theirs['p50']:.6f} N, p95 {mine['p95']:.6f} / "
          f"{theirs['p95']:.6f} N (batched / drake): largest relative difference {worst:.1e} (target <= 1e-6); "
          f"took over {mine['took_over']} / {theirs['took_over']}", flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1000, help="draws of the batched Monte-Carlo (default 1000)")
    parser.add_argument("--drake-samples", type=int, default=None,
                        help="draws of the Drake engine's (default: --samples; fewer: its speed only)")
    parser.add_argument("--scenario", default="sim_sine_0.4hz_30mm")
    parser.add_argument("--mode", default="ftic+dob")
    parser.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000, 10000],
                        help="batch sizes of the scaling (default 10 100 1000 10000; none: skip)")
    parser.add_argument("--steps", type=int, default=3000,
                        help="steps timed per batch size (default 3000: a draw's set-up is part of its cost, and "
                             "shows less over a longer run)")
    parser.add_argument("--chunks", type=int, nargs="*", default=[],
                        help="draws per task to compare in the Monte-Carlo (for example 125 250 1000)")
    parser.add_argument("--no-montecarlo", action="store_true", help="skip part 1 (and 3): the scaling only")
    args = parser.parse_args()
    duration = load_scenario(args.scenario).duration
    drake_samples = args.drake_samples or args.samples
    if args.no_montecarlo:
        args.chunks = []

    if not args.no_montecarlo:
        rows = montecarlo_part(args, drake_samples)

    for supervised, kind in ((True, "supervised"), (False, "unsupervised")):
        steps = args.steps
        if args.sizes:
            batch_of(args.scenario, args.mode, 2, 10, supervised).run()   # the compiled code loaded before timing
        for n in args.sizes:
            loop = batch_of(args.scenario, args.mode, n, steps, supervised)
            start = time.perf_counter()
            loop.run(metrics=False)
            per_step = (time.perf_counter() - start) / steps
            print(f"scaling, {kind:12s}: N = {n:6d}: {per_step * 1e3:7.2f} ms a step, "
                  f"{n / (per_step * duration / 1e-3):8.1f} draws/s of the whole scenario in one process", flush=True)

    default = tasks.CHUNK_DRAWS
    for chunk in args.chunks:
        tasks.CHUNK_DRAWS = chunk
        again, seconds = timed_montecarlo(args.scenario, args.mode, args.samples, "batched")
        same = all(a["std"] == b["std"] for a, b in zip(again, rows))
        print(f"chunks of {chunk} draws: {seconds:.1f} s, {args.samples / seconds:.1f} draws/s; rows identical: {same}",
              flush=True)
    tasks.CHUNK_DRAWS = default


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
