"""Real-time factor of the closed loop (station + controller at 1 kHz) per mode, and the time of the
main job (`ropeclean compare`, what `make demo` runs) on this machine.

Target (issue): multibody + FTIC+DOB+SMC at least 5x real time; make demo under 10 min on 2 cores.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

from ropeclean_drake.scenarios import run_scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-demo", action="store_true", help="do not time the full comparison")
    args = parser.parse_args()
    print(f"{'station':10s} {'mode':14s} {'x real time':>12s}   (0.4 Hz sine scenario, 11 s simulated)")
    for plant in ("multibody", "linear"):
        for mode in ("ftic", "ftic+dob", "ftic+dob+smc"):
            r = run_scenario("sim_sine_0.4hz_30mm", mode, plant)
            print(f"{plant:10s} {mode:14s} {11.0 / r.wall_time:12.2f}")
    if not args.skip_demo:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "compare", "--quiet", "--out", out],
                           check=True, stdout=subprocess.DEVNULL)
            print(f"ropeclean compare (make demo): {time.perf_counter() - start:.0f} s on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
