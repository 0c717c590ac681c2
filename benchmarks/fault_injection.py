"""Fault-injection suite over the emulated bench: randomised episodes of every kind of fault.

Each episode (``ropeclean_drake.hardware.faults.run_episode``) must keep every command inside the
limits, reach the safe state within 50 ms of detection, and leave a readable, complete log.
Prints the counts per kind.
"""

import argparse
import collections
import tempfile
import time

from ropeclean_drake.hardware.faults import KINDS, run_episode


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=204)
    args = parser.parse_args()
    counts = collections.defaultdict(lambda: [0, 0])
    latencies = []
    failures = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as work:
        for k in range(args.episodes):
            kind = KINDS[k % len(KINDS)]
            ep = run_episode(kind, seed=k, workdir=work)
            counts[kind][0] += 1
            counts[kind][1] += ep.passed
            if ep.detected is not None and ep.safe is not None:
                latencies.append(ep.safe - ep.detected)
            if not ep.passed:
                failures.append((kind, k, ep.problems))
    print(f"{'fault':18s} {'episodes':>9s} {'passed':>7s}")
    for kind in KINDS:
        print(f"{kind:18s} {counts[kind][0]:9d} {counts[kind][1]:7d}")
    total = sum(c[0] for c in counts.values())
    passed = sum(c[1] for c in counts.values())
    print(f"{'all':18s} {total:9d} {passed:7d}   ({time.perf_counter() - start:.0f} s)")
    if latencies:
        print(f"detection -> safe state: max {1000 * max(latencies):.1f} ms over {len(latencies)} episodes")
    for f in failures[:10]:
        print("FAILED", f)


if __name__ == "__main__":
    main()
