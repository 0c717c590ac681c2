"""Real-time factor of each station driven by a sine at the 1 kHz control rate (20 s simulated).

The machine is shared and noisy: each figure is also given as a ratio to a reference measured in
the same run on the same machine (the bare plant with its servo for the multibody station; one
discrete C++ AffineSystem for the linear station), which is what the station's own design costs.
"""

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource, TrajectorySource, ZeroOrderHold

from ropeclean_drake import kinematics as k
from ropeclean_drake.analysis.sysid import _command_trajectory
from ropeclean_drake.drive import add_drive_servo, design_drive_gains
from ropeclean_drake.plant import add_unit_and_wall
from ropeclean_drake.station import StationConfig, make_station


def realtime_factor(diagram, duration):
    sim = Simulator(diagram)
    sim.Initialize()
    start = time.perf_counter()
    sim.AdvanceTo(duration)
    return duration / (time.perf_counter() - start)


def station_diagram(config, duration):
    geom = config.load_geometry()
    _, _, traj = _command_trajectory(geom, config.initial_pose, 0, 0.008, 0.5, duration, 1e-3)
    builder = DiagramBuilder()
    st = builder.AddSystem(make_station(config))
    src = builder.AddSystem(TrajectorySource(traj))
    hold = builder.AddSystem(ZeroOrderHold(1e-3, 2))
    builder.Connect(src.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), st.GetInputPort("ball_screw.position_command"))
    for name, size in (("sim.wall_offset", 2), ("brush.speed_command", 1)):
        builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(size))).get_output_port(), st.GetInputPort(name))
    return builder.Build()


def plant_reference(duration):
    builder = DiagramBuilder()
    handles = add_unit_and_wall(builder)
    cmd = add_drive_servo(builder, handles, design_drive_gains(handles), 1e-3)
    q0 = k.inverse(handles.geometry, 0.275, 0.0)
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.array(q0))).get_output_port(), cmd)
    hold = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(hold.get_output_port(), handles.plant.get_actuation_input_port(handles.wall))
    return builder.Build()


def affine_reference():
    builder = DiagramBuilder()
    sys_ = builder.AddSystem(AffineSystem(A=0.9 * np.eye(4), B=np.ones((4, 2)), f0=np.zeros(4), C=np.eye(4),
                                          D=np.zeros((4, 2)), y0=np.zeros(4), time_period=1e-3))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.ones(2))).get_output_port(), sys_.get_input_port())
    return builder.Build()


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    T = args.duration
    print(f"{'station':38s}{'x real time':>12s}{'reference':>11s}{'ratio':>7s}  target")
    ref_mb = realtime_factor(plant_reference(T), T)
    ref_lin = realtime_factor(affine_reference(), T)
    rows = [
        ("multibody, 1 ms plant", StationConfig(kind="multibody"), ref_mb, "8x"),
        ("multibody, 2 ms plant + 2 ms sampling", StationConfig(kind="multibody", time_step=2e-3, control_period=2e-3), ref_mb, ""),
        ("linear", StationConfig(kind="linear"), ref_lin, "200x"),
        ("linear, no load-cell noise", StationConfig.from_yaml("kind: linear\nload_cell: {noise_std: 0.0}"), ref_lin, ""),
    ]
    for label, config, ref, target in rows:
        rt = realtime_factor(station_diagram(config, T), T)
        print(f"{label:38s}{rt:12.1f}{ref:11.1f}{rt / ref:7.2f}  {target}")
    print("reference: multibody = bare plant + drive servo (1 ms); linear = one discrete C++ AffineSystem at 1 kHz")


if __name__ == "__main__":
    main()
