"""Fault-injection suite over the emulated bench: randomised episodes of every kind of fault.

Each episode (``ropeclean_drake.realtime.episodes.run_episode``) must keep every command inside the
limits, reach the safe state within 50 ms of detection, and leave a readable, complete log; a master
loss must make every drive quick-stop by itself in time. ``--realtime`` runs every episode paced at
real time against the emulator's own clock with the bus modelled (master loss needs it; in
lock-step it is left out). Prints the counts per kind. An episode the runner stopped because this
host could not hold the control rate is not judged: it is counted apart, with the runner's line.
"""

import argparse
import collections
import dataclasses
import tempfile
import time
from pathlib import Path

import yaml

from ropeclean_drake.config import to_dict
from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.realtime.episodes import KINDS, REALTIME_ONLY, run_episode


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=204)
    parser.add_argument("--realtime", action="store_true", help="paced, on the emulator's own clock")
    parser.add_argument("--rate", type=float, default=None, help="control rate, Hz (default: the bench's)")
    args = parser.parse_args()
    kinds = KINDS if args.realtime else tuple(k for k in KINDS if k not in REALTIME_ONLY)
    counts = collections.defaultdict(lambda: [0, 0])
    latencies = []
    failures = []
    slow = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as work:
        bench_path = "hardware/bench.yaml"
        if args.rate is not None:      # the packaged bench at another rate
            bench_path = str(Path(work) / "bench.yaml")
            Path(bench_path).write_text(yaml.safe_dump(to_dict(dataclasses.replace(BenchConfig.load(),
                                                                                    control_rate=args.rate))))
        for k in range(args.episodes):
            kind = kinds[k % len(kinds)]
            ep = run_episode(kind, seed=k, bench_path=bench_path, workdir=work, realtime=args.realtime)
            if ep.stopped_by.startswith("slow host"):
                slow.append((kind, k, ep.stopped_by))
                print("NOT JUDGED", kind, k, ep.stopped_by.split(";")[0], flush=True)
                continue
            counts[kind][0] += 1
            counts[kind][1] += ep.passed
            if ep.detected is not None and ep.safe is not None:
                latencies.append(ep.safe - ep.detected)
            if not ep.passed:
                failures.append((kind, k, ep.problems))
                print("FAILED", kind, k, ep.problems, flush=True)
    print(f"{'fault':18s} {'episodes':>9s} {'passed':>7s}")
    print(f"path: {'real time (wall clock, bus modelled)' if args.realtime else 'lock-step'}"
          f"{f', {args.rate:g} Hz' if args.rate else ''}")
    for kind in kinds:
        print(f"{kind:18s} {counts[kind][0]:9d} {counts[kind][1]:7d}")
    total = sum(c[0] for c in counts.values())
    passed = sum(c[1] for c in counts.values())
    print(f"{'all':18s} {total:9d} {passed:7d}   ({time.perf_counter() - start:.0f} s)")
    if latencies:
        print(f"detection -> safe state: max {1000 * max(latencies):.1f} ms over {len(latencies)} episodes")
    if slow:
        print(f"not judged: {len(slow)} episodes, this host too slow for the control rate ({slow[0][2].split(';')[0]})")
    for f in failures[:10]:
        print("FAILED", f, flush=True)


if __name__ == "__main__":
    main()
