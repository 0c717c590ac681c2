"""Closed loops in parallel threads of one process against the same runs one after another.

A simulated closed loop has no Python system at run time (every stage evaluates in C++), so
``Simulator.AdvanceTo`` runs without the GIL. Prints the wall time of N runs of one scenario
serially and in T threads, and the speed-up (target: 8 runs in 2 threads >= 1.6x on 2
cores). Building each diagram takes the GIL, so the speed-up is below the core count.
"""

import argparse
import os
import time

import numpy as np

from ropeclean_drake.scenarios import run_scenarios


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="sim_sine_0.4hz_30mm")
    parser.add_argument("--mode", default="ftic+dob+smc")
    parser.add_argument("--plant", default="multibody", choices=("multibody", "linear"))
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    jobs = [(args.scenario, args.mode, args.plant)] * args.runs
    run_scenarios(jobs[:1])   # warm-up: imports, first-call costs
    start = time.perf_counter()
    serial = run_scenarios(jobs, threads=1)
    t_serial = time.perf_counter() - start
    start = time.perf_counter()
    threaded = run_scenarios(jobs, threads=args.threads)
    t_threads = time.perf_counter() - start
    same = all(np.array_equal(a.force, b.force) for a, b in zip(serial, threaded))
    print(f"{args.runs} runs of {args.scenario} ({args.mode}, {args.plant}) on {os.cpu_count()} cores:")
    print(f"  serially        {t_serial:7.1f} s")
    print(f"  {args.threads} threads       {t_threads:7.1f} s")
    print(f"  speed-up        {t_serial / t_threads:7.2f}x   (target >= 1.6x with 2 threads)")
    print(f"  identical forces in both: {same}")


if __name__ == "__main__":
    main()
