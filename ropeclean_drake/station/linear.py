"""The linear station: the identified plant Pn per side (Eq. 4.23) behind the port contract.

Per side i, the pad is a reflected mass m on its drive's PID servo, pushed by the contact
F_i = F0 + ke_i (h_i - h0_i + w_i) + be_i (hdot_i + wdot_i), with w the wall (and brush)
displacement toward the unit. The PID is the drive's (``drive.pid_for_loaded_servo``): loaded by
the contact it follows a0_i / (s^2 + a1 s + a0_i), so that with ke_i = b0 / a0_i and
be_i = b1_i / a0_i the command-to-force transfer is Pn_i of Eq. (4.23) exactly (in N/m: the
thesis's N/mm x 1000); a wall push deflects the servo as it does on the multibody station
(``drive.disturbance_to_force``). ``linear.servo_mass`` is m (default: the multibody unit's
reflected mass per pad at mid-stroke). The servo is discretised exactly (zero-order hold) at ``time_step``
and, with the kinematics map, the contact, the wall rate and the load cells, forms one C++ ``AffineSystem``
(Drake's simulator pays per subsystem and step, so fewer is faster); nut commands map to pad distances through the Jacobian at the
initial pose (``linear.kinematics: linearised``) or the exact forward kinematics (``exact``).
The contact is bilateral here: the force may go below zero, which the multibody station's
unilateral contact does not allow.

With ``contact.disturbance: plant-input`` the station is the thesis's own disturbance model instead
(Eq. 4.18-4.21, Fig. 4.20): the wall's displacement is added to the servo's command, so that
F_i = F0 + Pn_i (dh_cmd_i + w_i); the pads themselves move with the command only (the nut
positions, their speeds and the pose leave the wall's share out).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import AffineSystem, Demultiplexer, Multiplexer

from ..physics import kinematics
from ..physics.disturbances import wall_map
from ..physics.drive import pid_for_loaded_servo, side_plants
from ..physics.plant import PAD_RADIUS
from ..physics.sensors import load_cell_system
from .common import add_brush, add_sensor_noise, export_sensor_ports, initial_ir_reading


def servo_contact_model(config):
    """Continuous (A, B) of both sides: state [dh, hdot, z] per side (z: the PID's integral,
    relative to the holding value), inputs [dh_cmd (2), w (2), wdot (2)].

    m hddot = kp (dh_cmd - dh) + ki z - kd hdot - ke (dh + w) - be (hdot + wdot),  zdot = dh_cmd - dh.
    Force above F0: ke dh + be hdot + ke w + be wdot (rows of ``force_rows``)."""
    m = config.linear.servo_mass
    Ac = np.zeros((6, 6)); Bc = np.zeros((6, 6))
    for i, (a1, a0, k_i, b_i) in enumerate(side_plants(config)):
        kp, ki, kd = pid_for_loaded_servo(m, k_i, b_i, a1, a0)
        r = 3 * i
        Ac[r, r + 1] = 1.0
        Ac[r + 1, r:r + 3] = [-(kp + k_i) / m, -(kd + b_i) / m, ki / m]
        Ac[r + 2, r] = -1.0
        Bc[r + 1, [i, 2 + i, 4 + i]] = [kp / m, -k_i / m, -b_i / m]
        Bc[r + 2, i] = 1.0
    return Ac, Bc


def force_rows(config) -> np.ndarray:
    """(2, 6) map from the servo states [dh, hdot, z] x 2 to the force above F0 (wall at rest)."""
    C = np.zeros((2, 6))
    for i, (_, _, k_i, b_i) in enumerate(side_plants(config)):
        C[i, 3 * i:3 * i + 2] = [k_i, b_i]
    return C


def _plant_system(config, geom, exact: bool):
    """``plant_matrices`` as one discrete C++ ``AffineSystem``, its default state set."""
    A, B, f0, C, D, y0, x_default = plant_matrices(config, geom, exact)
    system = AffineSystem(A, B, f0, C, D, y0, config.time_step)
    system.configure_default_state(x_default)
    return system


def plant_matrices(config, geom, exact: bool) -> tuple:
    """(A, B, f0, C, D, y0, default state) of the whole linear station, its load cells included:
    x' = A x + B u + f0, y = C x + D u + y0.

    Input u = [c (2), wall_offset (2), brush (2), load-cell noise (2)], where c is the nut command q_cmd
    (linearised kinematics: dh_cmd = Jh (q_cmd - q0)) or the pad-distance command dh_cmd
    relative to h0 (exact kinematics, computed upstream), and noise that of
    ``sensors.sensor_noise_sources``. State x = [dh1, hdot1, z1, dh2, hdot2, z2, w1_prev, w2_prev,
    s1, s2]: the servo of each side, discretised exactly (ZOH), the previous wall displacement
    for its backward-difference rate, and the load cells' last samples (``sensors.load_cell_system``).
    Output y = rows of ``OUTPUT_ROWS``: q (2), qdot (2), F (2), [x1, x2, wall_face_1,
    wall_face_2], the measured F (2).
    """
    T = config.time_step
    x1, x2 = config.initial_pose
    q0 = np.array(kinematics.inverse(geom, x1, x2))
    Jh = kinematics.ends_jacobian_q(geom, *q0, pose=(x1, x2))
    Jinv = np.linalg.inv(Jh)
    sides = side_plants(config)
    ke = np.array([p[2] for p in sides])
    be = np.array([p[3] for p in sides])
    W = wall_map(geom)

    Ac, Bc = servo_contact_model(config)
    Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(6), np.zeros((6, 6))), T, "zoh")
    cmd_map, cmd_offset = (np.eye(2), np.zeros(2)) if exact else (Jh, -Jh @ q0)
    nu = 8
    # u = [c, wall_offset, brush, noise] -> [dh_cmd, w, wdot]: wdot by backward difference on w_prev.
    Uw = np.hstack([np.zeros((2, 2)), W, np.eye(2), np.zeros((2, 2))])
    plant_input = config.contact.disturbance == "plant-input"
    # state: 6 servo states, w_prev (2), load-cell samples (2); in the thesis's model also the servo's
    # response to the wall alone (6), the share of the wall in the servo's state (not the pads' motion)
    n = 16 if plant_input else 10
    A = np.zeros((n, n)); B = np.zeros((n, nu)); f0 = np.zeros(n)
    A[:6, :6] = Ad
    B[:6, :2] = Bd[:, :2] @ cmd_map
    f0[:6] = Bd[:, :2] @ cmd_offset
    if plant_input:   # the thesis's model: w added to the plant's input, F = Pn (u_t + w)
        B[:6, :] += Bd[:, :2] @ Uw
        A[10:, 10:], B[10:, :] = Ad, Bd[:, :2] @ Uw
    else:             # the wall pushes the pad through the contact onto the yielding servo
        B[:6, :] += (Bd[:, 2:4] + Bd[:, 4:6] / T) @ Uw
        A[:6, 6:8] = -Bd[:, 4:6] / T
    B[6:8, :] = Uw

    dh = np.zeros((2, n)); dh[0, 0] = dh[1, 3] = 1.0
    hdot = np.zeros((2, n)); hdot[0, 1] = hdot[1, 4] = 1.0
    w_prev = np.zeros((2, n)); w_prev[:, 6:8] = np.eye(2)
    if plant_input:   # the force of the pad's own motion: the wall has moved its command
        force_C, force_D = np.diag(ke) @ dh + np.diag(be) @ hdot, np.zeros((2, nu))
    else:
        force_C = np.diag(ke) @ dh + np.diag(be) @ hdot - np.diag(be / T) @ w_prev
        force_D = np.diag(ke + be / T) @ Uw
    measured = np.zeros((2, n)); measured[:, 8:10] = np.eye(2)
    # the pads' own motion: the servo's state, less the wall's share of it in the thesis's model
    pad, vel = dh.copy(), hdot.copy()
    if plant_input:
        pad[0, 10] = pad[1, 13] = vel[0, 11] = vel[1, 14] = -1.0
    pose = np.array([[0.5, 0.5], [0.5, -0.5]]) / np.array([[1.0], [geom.d * np.cos(x2)]])
    C = np.vstack([Jinv @ pad, Jinv @ vel, force_C, pose @ pad, np.zeros((2, n)), measured])
    D = np.zeros((12, nu))
    D[4:6, :] = force_D
    D[8:10, :] = -Uw
    face0 = wall_faces_at_rest(config, geom)
    y0 = np.r_[q0, 0.0, 0.0, config.initial_force, config.initial_force, x1, x2, face0, 0.0, 0.0]
    # load cells: s' = F + offset + noise_std n, sampled with the plant
    cells = load_cell_system(config.load_cell, T)
    A[8:10, :] = force_C
    B[8:10, :] = force_D
    B[8:10, 6:] += cells.B()[:, 2:]
    f0[8:10] = config.initial_force + cells.f0()
    x_default = np.zeros(n)
    x_default[8:10] = config.initial_force + cells.f0()
    return A, B, f0, C, D, y0, x_default


class ExactEnds(LeafSystem):
    """Pad distances relative to h0 from nut positions, by the exact forward kinematics.

    At t = 0 the controller has not latched its operating point yet and its command is not a pose:
    the pads are then at h0 (0). Later, nut commands no pose reaches stop the run with an error."""

    def __init__(self, geom, h0):
        super().__init__()
        self._geom, self._h0 = geom, np.asarray(h0)
        self.DeclareVectorInputPort("q", 2)
        self.DeclareVectorOutputPort("dh", 2, self.CalcOutput)

    def CalcOutput(self, context, output: BasicVector):
        q1, q2 = self.get_input_port(0).Eval(context)
        h = None
        if math.isfinite(q1) and math.isfinite(q2):
            try:
                with np.errstate(all="ignore"):   # a non-pose (before the latch) may divide by zero
                    h1, h2 = kinematics.ends_from_nuts(self._geom, q1, q2)
                h = np.array([h1, h2]) if math.isfinite(h1) and math.isfinite(h2) else None
            except ValueError:
                pass
        if h is None and context.get_time() > 0:
            raise RuntimeError(f"linear station (exact kinematics): nut command ({q1}, {q2}) (m) reaches no pose")
        output.SetFromVector(np.zeros(2) if h is None else h - self._h0)


OUTPUT_ROWS = {"nut_position": slice(0, 2), "nut_velocity": slice(2, 4), "true_force": slice(4, 6),
               "pose_and_wall": slice(6, 10), "force_measured": slice(10, 12)}


def make(config, meshcat=None):
    """The linear station Diagram (the station registry's entry point); it has no geometry to draw."""
    if meshcat is not None:
        raise ValueError("Meshcat shows the multibody station's geometry; the linear station has none")
    return build_linear_station(config)


def build_linear_station(config):
    """The linear station Diagram (see module docstring)."""
    geom = config.load_geometry()
    exact = config.linear.kinematics == "exact"
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", _plant_system(config, geom, exact))
    mux = builder.AddNamedSystem("plant_input", Multiplexer([2, 2, 2, 2]))
    builder.Connect(mux.get_output_port(), plant.get_input_port())
    if exact:
        x1, x2 = config.initial_pose
        ends = builder.AddNamedSystem("kinematics", ExactEnds(geom, kinematics.ends_from_pose(geom, x1, x2)))
        builder.Connect(ends.get_output_port(0), mux.get_input_port(0))
        builder.ExportInput(ends.get_input_port(0), "ball_screw.position_command")
    else:
        builder.ExportInput(mux.get_input_port(0), "ball_screw.position_command")
    builder.ExportInput(mux.get_input_port(1), "sim.wall_offset")
    builder.Connect(add_brush(builder, config, config.control_period), mux.get_input_port(2))
    noise = add_sensor_noise(builder, config)
    builder.Connect(noise["load_cell"], mux.get_input_port(3))

    split = builder.AddNamedSystem("plant_output", Demultiplexer(
        [rows.stop - rows.start for rows in OUTPUT_ROWS.values()]))
    builder.Connect(plant.get_output_port(), split.get_input_port())
    ports = {name: split.get_output_port(i) for i, name in enumerate(OUTPUT_ROWS)}
    faces = wall_faces_at_rest(config, geom)
    export_sensor_ports(builder, config, geom, position=ports["nut_position"], velocity=ports["nut_velocity"],
                        true_force=ports["true_force"], ir_input=ports["pose_and_wall"],
                        initial_ir=initial_ir_reading(config, faces), noise=noise,
                        measured=ports["force_measured"])
    diagram = builder.Build()
    diagram.set_name("linear_station")
    return diagram


def wall_faces_at_rest(config, geom) -> np.ndarray:
    """The wall faces at rest: where the pads at the initial pose press with the initial force."""
    h0 = np.array(kinematics.ends_from_pose(geom, *config.initial_pose))
    ke = np.array([p[2] for p in side_plants(config)])
    return h0 + PAD_RADIUS - config.initial_force / ke
