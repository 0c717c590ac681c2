"""Real-time factor of each station driven by a sine at the 1 kHz control rate, as a ratio to its
reference measured in the same run (``speed_common``): for the multibody station the bare plant with
its drive servo doing the station's own physics (the same run's nut commands and wall actuation
replayed, ``replay_floor``), with the static floor (pressing the wall at rest) printed too; one
discrete C++ AffineSystem for the linear station.

Targets: multibody station >= 0.9 of its reference, linear station >= 0.3 of its.
"""

import argparse

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource

from ropeclean_drake.analysis.sysid import command_trajectory
from ropeclean_drake.station import StationConfig, make_station
from speed_common import (affine_reference, plant_inputs, plant_reference, realtime_factor, realtime_factors,
                          replay_floor)


def station_diagram(config, duration):
    geom = config.load_geometry()
    _, _, traj = command_trajectory(geom, config.initial_pose, 0, 0.008, 0.5, duration, 1e-3)
    builder = DiagramBuilder()
    st = builder.AddNamedSystem("station", make_station(config))
    src = builder.AddSystem(TrajectorySource(traj))   # sampled by the station's drives, as a ZOH would
    builder.Connect(src.get_output_port(), st.GetInputPort("ball_screw.position_command"))
    for name, size in (("sim.wall_offset", 2), ("brush.speed_command", 1)):
        builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(size))).get_output_port(), st.GetInputPort(name))
    return builder.Build()


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per multibody run")
    args = parser.parse_args()
    T = args.duration
    ref_mb = realtime_factor(plant_reference(), T)
    ref_free = realtime_factor(plant_reference(pressing=False), T)
    ref_lin = realtime_factor(affine_reference(), 20 * T)
    print(f"references: bare plant + servo pressing the wall {ref_mb:.1f}x real time "
          f"(with the wall pushed away, no contact: {ref_free:.1f}x); one AffineSystem {ref_lin:.0f}x")
    print(f"{'station':38s}{'x real time':>12s}{'ratio':>7s}  target")
    rows = [
        ("multibody, 1 ms plant", StationConfig(kind="multibody"), ref_mb, T, ">= 0.9"),
        ("multibody, brush on", StationConfig.from_yaml("brush: {preset: general}"), ref_mb, T, ""),
        ("linear", StationConfig(kind="linear"), ref_lin, 20 * T, ">= 0.3"),
        ("linear, no load-cell noise", StationConfig.from_yaml("kind: linear\nload_cell: {noise_std: 0.0}"), ref_lin,
         20 * T, ""),
    ]
    for label, config, ref, duration, target in rows:
        config.noise_horizon = duration + 1.0
        diagram = station_diagram(config, duration)
        if config.kind == "multibody":   # against the floor doing this run's physics, interleaved
            floor = replay_floor(config, *plant_inputs(diagram, diagram.GetSubsystemByName("station"), duration))
            rt, floor = realtime_factors([diagram, floor], duration)
            print(f"{label:38s}{rt:12.1f}{rt / floor:7.2f}  {target:7s} (its replay floor {floor:.1f}x; "
                  f"{rt / ref:.2f} of the static floor)")
        else:
            rt = realtime_factor(diagram, duration)
            print(f"{label:38s}{rt:12.1f}{rt / ref:7.2f}  {target}")


if __name__ == "__main__":
    main()
