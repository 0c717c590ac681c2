"""Real-time factor of the closed loop (station + controller at 1 kHz, logged as ``run_scenario``
logs it) per mode, as a ratio to the references of ``station_speed`` measured in the same run, and
the time of the main job (``ropeclean compare``, what ``make demo`` runs).

Issue 12 targets: multibody closed loop >= 0.7 of the bare plant + servo, linear closed loop >= 0.1
of one AffineSystem, in every mode; ``make demo`` under 60 s on 2 cores.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

from ropeclean_drake.scenarios import run_scenario
from speed_common import affine_reference, plant_reference, realtime_factor


def loop_factor(plant, mode, repeats=3):
    best = 0.0
    for run in range(repeats + 1):
        result = run_scenario("sim_sine_0.4hz_30mm", mode, plant)
        if run:                  # wall_time: the simulation only (not the build or the metrics)
            best = max(best, 11.0 / result.wall_time)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-demo", action="store_true", help="do not time the full comparison")
    args = parser.parse_args()
    refs = {"multibody": realtime_factor(plant_reference(), 10.0), "linear": realtime_factor(affine_reference(), 200.0)}
    print(f"references: bare plant + servo pressing the wall {refs['multibody']:.1f}x, one AffineSystem "
          f"{refs['linear']:.0f}x real time")
    print(f"{'station':10s} {'mode':14s} {'x real time':>12s} {'ratio':>7s}   (0.4 Hz sine scenario, 11 s simulated)")
    for plant, target in (("multibody", ">= 0.7"), ("linear", ">= 0.1")):
        for mode in ("ftic", "ftic+dob", "ftic+dob+smc"):
            rt = loop_factor(plant, mode)
            print(f"{plant:10s} {mode:14s} {rt:12.1f} {rt / refs[plant]:7.3f}   target {target}")
    if not args.skip_demo:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "compare", "--quiet", "--out", out],
                           check=True, stdout=subprocess.DEVNULL)
            print(f"ropeclean compare (make demo): {time.perf_counter() - start:.0f} s on {os.cpu_count()} cores "
                  "(target < 60 s)")


if __name__ == "__main__":
    main()
