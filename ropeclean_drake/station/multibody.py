"""The multibody station: Drake plant of the unit and the moving wall behind the port contract.

Inside: the SAP plant (``plant``), the EPOS2 servo emulation on the nuts (``drive_servo``, a
discrete C++ AffineSystem), the wall segments' stiff position servo (a stateless PD) following ``sim.wall_offset`` plus
the brush eccentricity, and the sensors. The pad forces come straight from the plant's
generalized contact forces on the wall segments' joints (each segment touches one pad only),
so no contact-results reader runs in the loop.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantVectorSource, Gain, MatrixGain, Multiplexer,
                                        StateInterpolatorWithDiscreteDerivative)

from .. import kinematics
from ..drive import add_drive_servo, design_drive_gains
from ..dynamics import actuator_forces
from ..plant import add_unit_and_wall
from .common import add_brush, export_sensor_ports, wall_map


def _add_wall_servo(builder, handles, config, wall_target_port):
    """Stiff PD servo (with velocity feed-forward) moving each wall segment to its target."""
    plant = handles.plant
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), [handles.wall]) / 2.0
    omega = 2 * math.pi * config.wall_bandwidth_hz
    kp, kd = mass * omega ** 2, 2 * 0.7 * mass * omega
    interp = builder.AddNamedSystem("wall_target_state", StateInterpolatorWithDiscreteDerivative(
        2, config.time_step, suppress_initial_transient=True))
    builder.Connect(wall_target_port, interp.get_input_port())
    # A stateless PD as one MatrixGain on [desired (q, v); measured (q, v)]: a PidController with
    # ki = 0 would still carry two continuous states, and SymbolicVectorSystem (the controller's
    # stages) cannot sit in a diagram with continuous state on Drake 1.51.
    mux = builder.AddNamedSystem("wall_servo_input", Multiplexer([4, 4]))
    gain = np.hstack([kp * np.eye(2), kd * np.eye(2), -kp * np.eye(2), -kd * np.eye(2)])
    pd = builder.AddNamedSystem("wall_servo", MatrixGain(gain))
    builder.Connect(interp.get_output_port(), mux.get_input_port(0))
    builder.Connect(plant.get_state_output_port(handles.wall), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), pd.get_input_port())
    builder.Connect(pd.get_output_port(), plant.get_actuation_input_port(handles.wall))
    return interp


def _state_selector(plant, rows):
    """MatrixGain picking entries (by index into the plant's full state) from the state port."""
    n = plant.num_multibody_states()
    select = np.zeros((len(rows), n))
    for r, index in enumerate(rows):
        select[r, index] = 1.0
    return MatrixGain(select)


def build_multibody_station(config, meshcat=None):
    """(Diagram, UnitPlant handles) of the multibody station (drawn in ``meshcat`` if given)."""
    geom = config.load_geometry()
    builder = DiagramBuilder()
    handles = add_unit_and_wall(builder, geom, config.contact, config.time_step,
                                config.initial_pose, config.initial_force)
    plant = handles.plant
    nq = plant.num_positions()

    # Drives: the EPOS2 position loops, holding the initial contact force from t = 0.
    gains = design_drive_gains(handles, config.servo_pose or config.initial_pose)
    x1, x2 = config.initial_pose
    holding = actuator_forces(geom, kinematics.inverse(geom, x1, x2), np.full(2, config.initial_force))
    command = add_drive_servo(builder, handles, gains, config.time_step, holding)
    builder.ExportInput(command, "ball_screw.position_command")

    # Wall: face = face0 - W [u, phi] - brush eccentricity.
    brush_port = add_brush(builder, config, config.control_period)
    wall_sum = builder.AddNamedSystem("wall_target", Adder(3, 2))
    to_wall = builder.AddNamedSystem("wall_offset", MatrixGain(-wall_map(geom)))
    builder.Connect(to_wall.get_output_port(), wall_sum.get_input_port(0))
    builder.ExportInput(to_wall.get_input_port(), "sim.wall_offset")
    face0 = builder.AddNamedSystem("wall_face0", ConstantVectorSource(handles.wall_face0))
    builder.Connect(face0.get_output_port(), wall_sum.get_input_port(1))
    if brush_port is not None:
        neg = builder.AddNamedSystem("brush_to_wall", Gain(-1.0, 2))
        builder.Connect(brush_port, neg.get_input_port())
        builder.Connect(neg.get_output_port(), wall_sum.get_input_port(2))
    else:
        zero = builder.AddNamedSystem("no_brush", ConstantVectorSource(np.zeros(2)))
        builder.Connect(zero.get_output_port(), wall_sum.get_input_port(2))
    _add_wall_servo(builder, handles, config, wall_sum.get_output_port())

    # Measurements from the plant state and the wall segments' generalized contact forces.
    q_idx = [j.position_start() for j in handles.nut_joints]
    v_idx = [nq + j.velocity_start() for j in handles.nut_joints]
    pose_idx = [handles.unit_joints["x1"].position_start(), handles.unit_joints["x2"].position_start()]
    wall_idx = [j.position_start() for j in handles.wall_joints]
    state = plant.get_state_output_port()
    picks = {}
    for name, rows in {"nut_position": q_idx, "nut_velocity": v_idx, "pose_and_wall": pose_idx + wall_idx}.items():
        sel = builder.AddNamedSystem(name, _state_selector(plant, rows))
        builder.Connect(state, sel.get_input_port())
        picks[name] = sel.get_output_port()
    export_sensor_ports(builder, config, geom, position=picks["nut_position"], velocity=picks["nut_velocity"],
                        true_force=plant.get_generalized_contact_forces_output_port(handles.wall),
                        ir_input=picks["pose_and_wall"])
    if meshcat is not None:
        from pydrake.visualization import AddDefaultVisualization
        AddDefaultVisualization(builder, meshcat)
    diagram = builder.Build()
    diagram.set_name("multibody_station")
    return diagram, handles
