"""The multibody station: Drake plant of the unit and the moving wall behind the port contract.

Inside: the SAP plant (``plant``), the EPOS2 servo emulation on the nuts (``drive_servo``, a
discrete C++ AffineSystem), the wall segments' stiff position servo (one more, ``wall_servo``)
following ``sim.wall_offset`` plus the brush eccentricity, and the sensors: every system in C++. The pad forces come straight from the plant's
generalized contact forces on the wall segments' joints (each segment touches one pad only),
so no contact-results reader runs in the loop.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, MatrixGain, Multiplexer

from ..physics import kinematics
from ..physics.disturbances import wall_map
from ..physics.drive import add_drive_servo, design_drive_gains
from ..physics.dynamics import actuator_forces
from ..physics.plant import add_unit_and_wall
from .common import add_brush, add_sensor_noise, export_sensor_ports, initial_ir_reading


def wall_servo_system(handles, config, geom) -> AffineSystem:
    """The wall segments' stiff PD position servo (velocity feed-forward) as one discrete C++ system.

    Input [wall_offset (2), brush displacement (2), wall state (q (2), v (2))]. The target is
    face = face0 - W [u, phi] - brush; its velocity is the backward difference of the sampled
    target, (x0 - x1) / T with x0, x1 the last two samples (as Drake's
    ``StateInterpolatorWithDiscreteDerivative``; both start at face0, so the velocity starts at
    zero). Output the segments' forces kp (target - q) + kd (velocity - v).
    """
    plant, T = handles.plant, config.time_step
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), [handles.wall]) / 2.0
    omega = 2 * math.pi * config.multibody.wall_bandwidth_hz
    kp, kd = mass * omega ** 2, 2 * 0.7 * mass * omega
    I, Z = np.eye(2), np.zeros((2, 2))
    target = np.hstack([-wall_map(geom), -I, Z, Z])      # face - face0 from the input
    A = np.block([[Z, Z], [I, Z]])                       # x0' = target, x1' = x0
    B = np.vstack([target, np.zeros((2, 8))])
    f0 = np.r_[handles.wall_face0, np.zeros(2)]
    C = np.hstack([kd / T * I, -kd / T * I])
    D = kp * target + np.hstack([Z, Z, -kp * I, -kd * I])
    system = AffineSystem(A, B, f0, C, D, kp * handles.wall_face0, T)
    system.configure_default_state(np.r_[handles.wall_face0, handles.wall_face0])
    return system


def _state_selector(plant, rows):
    """MatrixGain picking entries (by index into the plant's full state) from the state port."""
    n = plant.num_multibody_states()
    select = np.zeros((len(rows), n))
    for r, index in enumerate(rows):
        select[r, index] = 1.0
    return MatrixGain(select)


def add_plant_and_drives(builder, config, geom, holding_force: float | None = None):
    """The unit and the wall (``add_unit_and_wall``) and the EPOS2 position loops on the nuts, holding
    ``holding_force`` per pad (default the initial contact force) from t = 0: (UnitPlant handles, the
    drives' nut-command input port)."""
    handles = add_unit_and_wall(builder, geom, config.contact, config.time_step,
                                config.initial_pose, config.initial_force)
    gains = design_drive_gains(handles, config.multibody.servo_pose or config.initial_pose)
    x1, x2 = config.initial_pose
    force = config.initial_force if holding_force is None else holding_force
    holding = actuator_forces(geom, kinematics.inverse(geom, x1, x2), np.full(2, force))
    return handles, add_drive_servo(builder, handles, gains, config.time_step, holding)


def build_multibody_station(config, meshcat=None):
    """(Diagram, UnitPlant handles) of the multibody station (drawn in ``meshcat`` if given)."""
    geom = config.load_geometry()
    builder = DiagramBuilder()
    handles, command = add_plant_and_drives(builder, config, geom)
    plant = handles.plant
    nq = plant.num_positions()
    builder.ExportInput(command, "ball_screw.position_command")

    # Wall: face = face0 - W [u, phi] - brush eccentricity, held by its servo.
    brush_port = add_brush(builder, config, config.control_period)
    servo = builder.AddNamedSystem("wall_servo", wall_servo_system(handles, config, geom))
    servo_in = builder.AddNamedSystem("wall_servo_input", Multiplexer([2, 2, 4]))
    builder.ExportInput(servo_in.get_input_port(0), "sim.wall_offset")
    builder.Connect(brush_port, servo_in.get_input_port(1))
    builder.Connect(plant.get_state_output_port(handles.wall), servo_in.get_input_port(2))
    builder.Connect(servo_in.get_output_port(), servo.get_input_port())
    builder.Connect(servo.get_output_port(), plant.get_actuation_input_port(handles.wall))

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
                        ir_input=picks["pose_and_wall"],
                        initial_ir=initial_ir_reading(config, handles.wall_face0),
                        noise=add_sensor_noise(builder, config))
    if meshcat is not None:
        from pydrake.visualization import AddDefaultVisualization
        AddDefaultVisualization(builder, meshcat)
    diagram = builder.Build()
    diagram.set_name("multibody_station")
    return diagram, handles


def make(config, meshcat=None):
    """The multibody station Diagram (the station registry's entry point)."""
    return build_multibody_station(config, meshcat)[0]
