"""Real-time loop timing of the bench, and the bus-load budget, at 500 Hz and 1 kHz.

The emulated bench runs in its own process (``ropeclean emulate-bench``) on python-can's
``udp_multicast`` interface, so that the bench's process owns its interpreter as it would on a real
bus; ``--in-process`` runs the emulator inside the bench's process instead (the two then share one
GIL, which is what bounds the loop there). Prints the bus-load budget of the slimmed PDO map (and
of the map before it), the achieved rate, deadline misses (a cycle more than one period behind the
wall clock), lateness percentiles, TPDOs that came after their wait, and the process's CPU share.
Target: under 0.5 % misses.
"""

import argparse
import dataclasses
import os
import tempfile
from pathlib import Path

import numpy as np
import yaml

from ropeclean_drake.config import to_dict
from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.hardware.pdo import describe_budget, frame_bits, legacy_budget_bits
from ropeclean_drake.realtime.runner import read_log, run_bench
from ropeclean_drake.hardware.bus import budget_of
from ropeclean_drake.emulator.process import start_emulator, udp_bench

REPO = Path(__file__).resolve().parent.parent


def run(rate: float, duration: float, in_process: bool, pipelined: bool) -> dict:
    seen = {}
    hook = lambda t, io: seen.setdefault("io", io)   # noqa: E731
    c0 = os.times()
    if in_process:
        bench = BenchConfig.load("hardware/bench.yaml")
        path = Path(tempfile.mkstemp(suffix=".yaml")[1])
        path.write_text(yaml.safe_dump(to_dict(dataclasses.replace(bench, control_rate=rate, pipelined=pipelined))))
        r = run_bench(str(path), emulate=True, realtime=True, duration=duration,
                      log_path=f"results/bench_timing_{int(rate)}.csv", on_cycle=hook)
    else:
        path = udp_bench(rate, pipelined)
        emulator = start_emulator(path, duration + 30)
        try:
            r = run_bench(str(path), emulate=False, realtime=True, duration=duration,
                          log_path=f"results/bench_timing_{int(rate)}.csv", on_cycle=hook)
        finally:
            emulator.terminate()
            emulator.wait(10)
    c1 = os.times()
    late = r.lateness * 1000
    io = seen.get("io")
    wall = np.atleast_1d(read_log(r.log).get("wall_time", np.zeros(0)))
    return {"rate": rate, "achieved": (len(wall) - 1) / max(1e-9, wall[-1] - wall[0]) if wall.size > 1 else 0.0,
            "misses": r.misses, "miss_pct": 100 * r.misses / max(1, late.size),
            "p50": np.percentile(late, 50) if late.size else np.nan, "p99": np.percentile(late, 99) if late.size else np.nan,
            "late_frames": sum(d.late_frames for d in io.screws) if io else -1,
            "cpu": (c1.user + c1.system - c0.user - c0.system) / r.wall_time, "stopped_by": r.stopped_by}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="s of bench time per run")
    parser.add_argument("--in-process", action="store_true", help="the emulator inside the bench's process")
    parser.add_argument("--no-pipeline", action="store_true", help="wait for each SYNC's TPDOs within its cycle")
    parser.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0])
    args = parser.parse_args()
    bench = BenchConfig.load("hardware/bench.yaml")
    for rate in (500.0, 1000.0):
        b = budget_of(dataclasses.replace(bench, control_rate=rate))
        legacy = (legacy_budget_bits(), legacy_budget_bits(True))
        print(f"{describe_budget(b)}; the map before: {legacy[0]} bits ({legacy[1]} worst case), "
              f"{100 * legacy[0] * rate / bench.bitrate:.0f} % ({100 * legacy[1] * rate / bench.bitrate:.0f} %)")
    print(f"one frame: SYNC {frame_bits(0)} bits, 6-byte RPDO {frame_bits(6)}, 8-byte TPDO {frame_bits(8)}")
    where = "in the bench's process" if args.in_process else "in its own process (udp_multicast)"
    print(f"\nemulator {where}, {'in-cycle wait' if args.no_pipeline else 'pipelined'}:")
    print(f"{'rate (Hz)':>10s} {'achieved':>9s} {'misses':>7s} {'miss %':>7s} {'p50 late':>9s} {'p99 late':>9s} "
          f"{'late TPDO':>9s} {'CPU':>5s}")
    for rate in args.rates:
        m = run(rate, args.duration, args.in_process, not args.no_pipeline)
        print(f"{m['rate']:10.0f} {m['achieved']:9.1f} {m['misses']:7d} {m['miss_pct']:7.2f} {m['p50']:7.2f}ms "
              f"{m['p99']:7.2f}ms {m['late_frames']:9d} {m['cpu']:5.2f}   ({m['stopped_by']})", flush=True)


if __name__ == "__main__":
    main()
