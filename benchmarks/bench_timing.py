"""Real-time loop timing over the emulated bench (hardware station + FTIC+DOB + virtual CAN).

Achieved loop rate, deadline-miss rate (a cycle later than one period behind the wall clock)
and lateness percentiles, at 500 Hz and 1 kHz. Target: 500 Hz with under 0.5 % misses.
"""

import argparse

import numpy as np

from ropeclean_drake.hardware.runner import run_bench


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    print(f"{'rate (Hz)':>10s} {'achieved':>9s} {'misses':>8s} {'miss %':>7s} {'p50 late':>9s} {'p99 late':>9s} {'max late':>9s}")
    for rate in (500.0, 1000.0):
        r = run_bench(scenario="sim_sine_0.1hz_30mm", mode="ftic+dob", emulate=True, realtime=True,
                      duration=args.duration, control_rate=rate, log_path=f"results/bench_timing_{int(rate)}.csv")
        late = r.lateness * 1000
        print(f"{rate:10.0f} {r.rows / r.wall_time:9.1f} {r.misses:8d} {100 * r.misses / max(1, late.size):7.2f} "
              f"{np.percentile(late, 50):8.2f}ms {np.percentile(late, 99):8.2f}ms {late.max():8.2f}ms   ({r.stopped_by})")


if __name__ == "__main__":
    main()
