"""The EPOS2 position loop, emulated outside the plant (thesis Sec. 2.2.3, Eq. 4.23).

The identified plant factors as servo x contact: Pn(s) = 450/(s^2 + 35 s + 450) x (ke + be s).
Each drive runs an independent PID on its nut (proportional and integral on the position
error, derivative on the measured velocity, as a drive with no velocity feed-forward), here a
discrete C++ ``AffineSystem`` stepped with the plant. Loaded
by the reflected mass m and the reflected contact stiffness k and damping c of its nut, the
closed loop is

    q / q_cmd = (kp s + ki) / (m s^3 + (kd + c) s^2 + (kp + k) s + ki).

Choosing kp = a0 m, ki = a0 k / a1 and kd = a1 m + k / a1 - c makes the numerator cancel the
real pole exactly, leaving q / q_cmd = a0 / (s^2 + a1 s + a0): the servo factor of Pn. Gains
are fixed, designed at one pose, as on a real drive; elsewhere on the stroke the reflected
mass and stiffness differ, and so does the servo (a real plant variation that the DOB bears).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.primitives import AffineSystem, Multiplexer

from ..model import polynomials, thesis
from ..model.loops import pn_coefficients
from . import kinematics

JOINT_ORDER = ("x1", "x2", "q1", "q2", "hinge_1", "hinge_2")


@dataclasses.dataclass
class DriveGains:
    """Per-drive PID gains (SI: N/m, N/(m s), N s/m), one entry per nut."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray


def pid_for_loaded_servo(m, k, c, a1: float = thesis.PN_A1, a0: float = thesis.PN_A0):
    """(kp, ki, kd) making a mass m loaded by stiffness k and damping c follow a0/(s^2 + a1 s + a0).

    Works elementwise on arrays (one drive per entry). Raises if the damping would go negative.
    """
    m, k, c = (np.asarray(v, float) for v in (m, k, c))
    kd = a1 * m + k / a1 - c
    if np.any(kd <= 0):
        raise ValueError(f"servo design needs negative damping ({kd}): the contact damping exceeds "
                         "what the servo target allows")
    return a0 * m, a0 * k / a1, kd


def disturbance_to_force(m, ke, be, a1: float = thesis.PN_A1, a0: float = thesis.PN_A0):
    """Transfer from a wall displacement toward the pad (m) to the contact force (N), one side.

    The servo (``pid_for_loaded_servo``) yields to the push: F/w = (ke + be s) N(s) / D(s) with
    N = m s^3 + kd s^2 + kp s + ki (the unloaded servo) and D = (m s + ke/a1)(s^2 + a1 s + a0).
    Returned as (num, den) polynomial coefficients, highest power first; for arrays of ke and be
    (one contact per entry), rows of them (``model.polynomials``).
    """
    m, ke, be = np.broadcast_arrays(*(np.asarray(v, float) for v in (m, ke, be)))
    kp, ki, kd = pid_for_loaded_servo(m, ke, be, a1, a0)
    num = polynomials.multiply(np.stack([be, ke], -1), np.stack([m, kd, kp, ki], -1))
    den = polynomials.multiply(np.stack([m, ke / a1], -1), [1.0, a1, a0])
    return num, den


def reflected_mass(handles, x1: float, x2: float) -> np.ndarray:
    """Unit mass matrix seen at the nuts, Gᵀ M G with G = d(joint positions)/d(q1, q2) (2x2, kg).

    G comes from central differences of the exact kinematics; M is the plant's mass matrix at
    the pose. This is the inertia term of the virtual-work relation (3.10)."""
    geom = handles.geometry
    plant = handles.plant
    context = plant.CreateDefaultContext()
    handles.set_unit_pose(context, x1, x2)

    def joint_vector(q):
        pose = kinematics.forward(geom, *q)
        values = handles.unit_positions(*pose)
        return np.array([values[name] for name in JOINT_ORDER])

    q = np.array(kinematics.inverse(geom, x1, x2, check=False))
    eps = 1e-6
    G = np.column_stack([(joint_vector(q + eps * e) - joint_vector(q - eps * e)) / (2 * eps)
                         for e in np.eye(2)])
    starts = [handles.unit_joints[name].velocity_start() for name in JOINT_ORDER]
    M = plant.CalcMassMatrix(context)[np.ix_(starts, starts)]
    return G.T @ M @ G


def reflected_contact(geom, x1: float, x2: float, ke: float, be: float):
    """Contact stiffness and damping seen at the nuts, Jhᵀ ke Jh and Jhᵀ be Jh (2x2)."""
    q = kinematics.inverse(geom, x1, x2, check=False)
    Jh = kinematics.ends_jacobian_q(geom, *q, pose=(x1, x2))
    return ke * Jh.T @ Jh, be * Jh.T @ Jh


def design_drive_gains(handles, pose=(0.275, 0.0), a1: float = thesis.PN_A1,
                       a0: float = thesis.PN_A0) -> DriveGains:
    """Diagonal PID gains whose loaded loop is a0/(s^2 + a1 s + a0) at ``pose``.

    Uses the diagonal of the reflected mass and contact matrices (independent drives); the
    neglected coupling moves the response by under 1.5 % / 1 deg at mid-stroke.
    """
    m = np.diag(reflected_mass(handles, *pose))
    K, B = reflected_contact(handles.geometry, *pose, handles.contact.stiffness,
                             handles.contact.damping)
    kp, ki, kd = pid_for_loaded_servo(m, np.diag(K), np.diag(B), a1, a0)
    return DriveGains(kp=kp, ki=ki, kd=kd)


def drive_servo_system(handles, gains: DriveGains, period: float, holding_force=(0.0, 0.0)) -> AffineSystem:
    """The two drives' PID as one discrete C++ ``AffineSystem`` (explicit-Euler integral).

    Input [q_cmd (2), unit state (positions; velocities)], output the nut forces (N):
        z_{k+1} = z_k + T (q_cmd - q),   tau = Kp (q_cmd - q) - Kd qdot + Ki z.
    The integral's default value holds ``holding_force`` (from ``dynamics.actuator_forces``), so
    a station built at rest starts at rest.
    """
    plant = handles.plant
    n_unit = plant.num_positions(handles.unit) + plant.num_velocities(handles.unit)
    unit_nq = plant.num_positions(handles.unit)
    Sq = np.zeros((2, n_unit)); Sv = np.zeros((2, n_unit))
    for row, joint in enumerate(handles.nut_joints):
        Sq[row, joint.position_start()] = 1.0
        Sv[row, unit_nq + joint.velocity_start()] = 1.0
    Kp, Ki, Kd = np.diag(gains.kp), np.diag(gains.ki), np.diag(gains.kd)
    A = np.eye(2)
    B = np.hstack([period * np.eye(2), -period * Sq])
    C = Ki
    D = np.hstack([Kp, -Kp @ Sq - Kd @ Sv])
    system = AffineSystem(A, B, np.zeros(2), C, D, np.zeros(2), period)
    system.configure_default_state(np.asarray(holding_force, float) / gains.ki)
    return system


def add_drive_servo(builder, handles, gains: DriveGains, period: float, holding_force=(0.0, 0.0)):
    """Wire the drive servo between the plant's unit state and its actuation.

    Returns the input port that takes the nut position command q_cmd (2).
    """
    plant = handles.plant
    n_unit = plant.num_positions(handles.unit) + plant.num_velocities(handles.unit)
    servo = builder.AddNamedSystem("drive_servo", drive_servo_system(handles, gains, period, holding_force))
    mux = builder.AddNamedSystem("drive_servo_input", Multiplexer([2, n_unit]))
    builder.Connect(mux.get_output_port(), servo.get_input_port())
    builder.Connect(plant.get_state_output_port(handles.unit), mux.get_input_port(1))
    builder.Connect(servo.get_output_port(), plant.get_actuation_input_port(handles.unit))
    return mux.get_input_port(0)


def side_plants(config):
    """[(a1, a0, ke, be)] per side in SI of the linear station's plant: Pn (``model.loops.pn_coefficients``)
    with the station's contact (``config.contact``) and each side's servo scale ``linear.a0_scale``."""
    ke_scale, be_scale = config.contact.scales()
    out = []
    for side in range(2):
        b1, b0, a1, a0 = pn_coefficients(config.linear.a0_scale[side], be_scale, ke_scale)
        out.append((a1, a0, b0 / a0, b1 / a0))
    return out
