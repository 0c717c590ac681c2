"""Shared by the speed benchmarks: real-time factors measured the same way, and the references.

Times are process CPU seconds (``time.process_time``), best of ``repeats`` after a warm-up run:
on a shared machine the wall clock also counts other users' work, the CPU time much less.
"""

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource

from ropeclean_drake.physics import kinematics as k
from ropeclean_drake.station import StationConfig
from ropeclean_drake.station.multibody import add_plant_and_drives


def realtime_factor(diagram, duration: float, repeats: int = 3) -> float:
    """Simulated seconds per CPU second of ``diagram`` over ``duration``: ``realtime_factors`` of one."""
    return realtime_factors([diagram], duration, repeats)[0]


def realtime_factors(diagrams, duration, repeats: int = 5) -> list:
    """``realtime_factor`` of each diagram, their runs interleaved (a, b, a, b, ...) so that a burst
    of another user's load hits them alike; best of ``repeats`` after one warm-up round.
    ``duration``: simulated seconds, one for all or one per diagram."""
    durations = list(duration) if np.ndim(duration) else [duration] * len(diagrams)
    best = [0.0] * len(diagrams)
    for run in range(repeats + 1):
        for i, (diagram, length) in enumerate(zip(diagrams, durations)):
            simulator = Simulator(diagram)
            simulator.Initialize()
            start = time.process_time()
            simulator.AdvanceTo(length, interruptible=False)
            if run:
                best[i] = max(best[i], length / max(time.process_time() - start, 1e-9))
    return best


def plant_reference(pressing: bool = True, force: float = 30.0):
    """The floor: the bare plant and its drive servo at the initial pose, nothing else (built by the
    multibody station's own ``add_plant_and_drives``).

    ``pressing``: the wall segments are held against the pads by a constant force (the contact the
    stations simulate). Without it (the reference of the issue's first table) the wall is pushed
    away within milliseconds and the plant steps with no contact at all, which is cheaper."""
    config = StationConfig(kind="multibody", initial_force=force)
    builder = DiagramBuilder()
    handles, cmd = add_plant_and_drives(builder, config, config.load_geometry(), force if pressing else 0.0)
    q0 = k.inverse(handles.geometry, *config.initial_pose)
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.array(q0))).get_output_port(), cmd)
    wall = builder.AddSystem(ConstantVectorSource(np.full(2, -force if pressing else 0.0)))
    builder.Connect(wall.get_output_port(), handles.plant.get_actuation_input_port(handles.wall))
    return builder.Build()


def affine_reference():
    """One discrete C++ AffineSystem at 1 kHz (4 states)."""
    builder = DiagramBuilder()
    system = builder.AddSystem(AffineSystem(A=0.9 * np.eye(4), B=np.ones((4, 2)), f0=np.zeros(4), C=np.eye(4),
                                            D=np.zeros((4, 2)), y0=np.zeros(4), time_period=1e-3))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.ones(2))).get_output_port(), system.get_input_port())
    return builder.Build()


def plant_inputs(diagram, station, duration: float):
    """Run ``diagram`` for ``duration`` and record, at every step, what its multibody ``station``'s
    plant was fed: the nut commands (the station's input) and the wall segments' actuation (its wall
    servo's output). Returns (times, nut commands (N, 2), wall actuation (N, 2)); each row holds over
    the step that starts at its time (a Python monitor reads them, so this run is not timed)."""
    from pydrake.systems.framework import EventStatus

    servo = station.GetSubsystemByName("wall_servo")
    command = station.GetInputPort("ball_screw.position_command")
    rows = []

    def record(root):
        context = station.GetMyContextFromRoot(root)
        rows.append((root.get_time(), command.Eval(context),
                     servo.get_output_port().Eval(servo.GetMyContextFromRoot(root))))
        return EventStatus.DidNothing()

    simulator = Simulator(diagram)
    simulator.set_monitor(record)
    simulator.AdvanceTo(duration, interruptible=False)
    times = np.array([r[0] for r in rows])
    keep = np.r_[np.diff(times) > 0, True]        # one row per time (the last one written there)
    return times[keep], np.array([r[1] for r in rows])[keep], np.array([r[2] for r in rows])[keep]


def replay_floor(station_config, times, nut_command, wall_actuation):
    """The floor doing the physics of a recorded run (``plant_inputs``): the bare plant and its drive
    servo, built by the multibody station's own ``add_plant_and_drives``, with the run's nut commands and wall actuation
    replayed from two C++ ``TrajectorySource``s. What a loop costs beyond it is the time it spends
    outside its plant; a static floor would also charge the loop with the plant's own extra work
    under motion (SAP costs more when the unit and the wall move)."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    builder = DiagramBuilder()
    handles, cmd = add_plant_and_drives(builder, station_config, station_config.load_geometry())
    for port, values in ((cmd, nut_command), (handles.plant.get_actuation_input_port(handles.wall), wall_actuation)):
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values.T)))
        builder.Connect(source.get_output_port(), port)
    return builder.Build()
