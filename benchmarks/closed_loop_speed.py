"""Real-time factor of the closed loop (station + controller at 1 kHz, logged as ``run_scenario``
logs it) per mode, as a ratio to its reference measured in the same run, and the time of the main
job (``ropeclean compare``, what ``make demo`` runs).

The multibody loop's reference is the bare plant and its drive servo doing the loop's own physics:
the nut commands and the wall actuation of the same run, replayed (``speed_common.replay_floor``;
its final state equals the loop's to the bit). The static floor (the plant pressing the wall at
rest) is printed too: SAP costs more when the unit and the wall move, and against the static floor
that cost would count as time outside the plant. The linear loop's reference is one AffineSystem.

Targets: multibody closed loop >= 0.7 of the bare plant + servo, linear closed loop >= 0.1
of one AffineSystem, in every mode; ``make demo`` under 60 s on 2 cores.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

from ropeclean_drake.scenarios import scenario_loop
from speed_common import (affine_reference, plant_inputs, plant_reference, realtime_factor, realtime_factors,
                          replay_floor)

SCENARIO, DURATION = "sim_sine_0.4hz_30mm", 11.0


def loop_factors(plant, mode):
    """(the loop's real-time factor, its replay floor's; None for the linear station)."""
    loop = scenario_loop(SCENARIO, mode, plant)
    if plant != "multibody":
        return realtime_factor(loop.diagram, DURATION), None
    floor = replay_floor(loop.station_config, *plant_inputs(loop.diagram, loop.station, DURATION))
    return tuple(realtime_factors([loop.diagram, floor], DURATION))   # interleaved


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demo", action="store_true", help="also time the full comparison (make demo, about 2 min)")
    parser.add_argument("--skip-demo", action="store_true", help=argparse.SUPPRESS)   # the default now
    args = parser.parse_args()
    static, affine = realtime_factor(plant_reference(), 10.0), realtime_factor(affine_reference(), 200.0)
    print(f"references: bare plant + servo pressing the wall at rest {static:.1f}x, one AffineSystem "
          f"{affine:.0f}x real time")
    print(f"{'station':10s} {'mode':14s} {'x real time':>12s} {'floor':>7s} {'ratio':>7s} {'to static':>9s}   "
          f"({SCENARIO}, {DURATION:.0f} s simulated)")
    for plant, target in (("multibody", ">= 0.7"), ("linear", ">= 0.1")):
        for mode in ("ftic", "ftic+dob", "ftic+dob+smc"):
            rt, floor = loop_factors(plant, mode)
            if floor is None:
                print(f"{plant:10s} {mode:14s} {rt:12.1f} {affine:7.0f} {rt / affine:7.3f} {'':9s}   target {target}")
            else:
                print(f"{plant:10s} {mode:14s} {rt:12.1f} {floor:7.1f} {rt / floor:7.3f} {rt / static:9.3f}   "
                      f"target {target}")
    if args.demo and not args.skip_demo:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "compare", "--quiet", "--out", out],
                           check=True, stdout=subprocess.DEVNULL)
            print(f"ropeclean compare (make demo): {time.perf_counter() - start:.0f} s on {os.cpu_count()} cores "
                  "(target < 60 s)")


if __name__ == "__main__":
    main()
