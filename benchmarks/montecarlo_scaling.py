"""Monte-Carlo scaling: the wall time of N linear-station draws on a LocalCluster of 1
and of 2 workers, the speed-up, and the cost of one draw (a worker's seconds per run).

Target: speed-up >= 1.7x with 2 workers for 1000 draws (``--samples 1000``, about 25 minutes on
2 cores; the default, 100, takes about 3). The CSVs of the two runs must be identical (checked here too).
"""

import argparse
import filecmp
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ropeclean_drake.montecarlo import run_montecarlo, write_csv  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=100, help="draws per run (default 100; the target is for 1000)")
    parser.add_argument("--scenario", default="sim_sine_0.4hz_30mm")
    parser.add_argument("--mode", default="ftic+dob")
    args = parser.parse_args()
    times, files = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            start = time.perf_counter()
            rows = run_montecarlo(args.scenario, [args.mode], args.samples, seed=0, plant="linear",
                                  workers=workers, progress=False)
            times[workers] = time.perf_counter() - start
            files[workers] = Path(tmp) / f"w{workers}.csv"
            write_csv(rows, files[workers])
            per_run = sum(r["wall_time"] for r in rows) / len(rows)
            print(f"{args.samples} linear draws ({args.scenario}, {args.mode}), {workers} worker(s): "
                  f"{times[workers]:.1f} s; {per_run:.3f} s of a worker per draw", flush=True)
        same = filecmp.cmp(files[1], files[2], shallow=False)
    print(f"speed-up with 2 workers: {times[1] / times[2]:.2f}x (target >= 1.7x); CSVs identical: {same}")


if __name__ == "__main__":
    main()
