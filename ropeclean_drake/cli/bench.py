"""``ropeclean bench``: the controller on the hardware station, real or emulated."""

from __future__ import annotations


def cmd_bench(args) -> int:
    import numpy as np

    from ..hardware.runner import run_bench
    result = run_bench(args.config, args.scenario, args.mode, emulate=args.emulate, realtime=not args.fast,
                       duration=args.duration, log_path=args.log, control_rate=args.rate)
    keep = result.t >= 1.0
    f = result.force[keep] if keep.any() else result.force
    print(f"{result.rows} samples over {result.duration:g} s of bench time in {result.wall_time:.1f} s; "
          f"stopped by: {result.stopped_by}")
    if len(f):
        print(f"force STD {np.nanstd(f):.3f} N, max-min {np.nanmax(f) - np.nanmin(f):.3f} N (from t = 1 s)")
    if result.lateness.size:
        print(f"deadline misses {result.misses} ({100 * result.misses / result.lateness.size:.2f} %), "
              f"lateness p99 {1000 * np.percentile(result.lateness, 99):.2f} ms")
    print(f"log: {result.log}")
    return 0 if result.stopped_by in ("end", "interrupt") else 1
