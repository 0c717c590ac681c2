"""Shared by the speed benchmarks: real-time factors measured the same way, and the references.

Times are process CPU seconds (``time.process_time``), best of ``repeats`` after a warm-up run:
on a shared machine the wall clock also counts other users' work, the CPU time much less.
"""

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource

from ropeclean_drake import kinematics as k
from ropeclean_drake.drive import add_drive_servo, design_drive_gains
from ropeclean_drake.dynamics import actuator_forces
from ropeclean_drake.plant import add_unit_and_wall


def realtime_factor(diagram, duration: float, repeats: int = 3) -> float:
    best = 0.0
    for run in range(repeats + 1):
        simulator = Simulator(diagram)
        simulator.Initialize()
        start = time.process_time()
        simulator.AdvanceTo(duration, interruptible=False)
        factor = duration / max(time.process_time() - start, 1e-9)
        if run:
            best = max(best, factor)
    return best


def plant_reference(pressing: bool = True, force: float = 30.0):
    """The floor: the bare plant and its drive servo at the initial pose, nothing else.

    ``pressing``: the wall segments are held against the pads by a constant force (the contact the
    stations simulate). Without it (the reference of the issue's first table) the wall is pushed
    away within milliseconds and the plant steps with no contact at all, which is cheaper."""
    builder = DiagramBuilder()
    handles = add_unit_and_wall(builder)
    q0 = k.inverse(handles.geometry, 0.275, 0.0)
    holding = actuator_forces(handles.geometry, q0, np.full(2, force)) if pressing else (0.0, 0.0)
    cmd = add_drive_servo(builder, handles, design_drive_gains(handles), 1e-3, holding)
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
