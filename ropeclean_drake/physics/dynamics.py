"""Virtual-work relation between ball-screw forces and forces on the head, thesis Sec. 3.2.

With the head pose x = (x1, x2) moving as dx = J dq (``kinematics.jacobian``), virtual work of the
nut forces tau and the generalized forces on the head Q_x, less the head's inertia, vanishes
(Eq. 3.10):

    tau . dq + (Q_x - M_x xddot) . dx = 0   =>   tau = -J^T (Q_x - M_x xddot)          (3.21)

with xddot = J qddot + Jdot qdot (Eq. 3.9). The thesis writes the same as
tau = (m(J qdot + J qddot) - F) J, with its J's product order and Jdot slip; this is the
correctly transposed form. The pads' normal forces f = (f1, f2) (compression positive, pushing
the head back toward the platform) act at h1, h2, so Q_x = -(dh/dx)^T f, and at rest
tau = (dh/dq)^T f. The link and nut inertia are neglected here as in the thesis; the multibody
plant includes them (``drive.reflected_mass``).
"""

from __future__ import annotations

import numpy as np

from . import kinematics
from .kinematics import Geometry


def head_generalized_force(geom: Geometry, x2: float, pad_forces) -> np.ndarray:
    """Q_x = -(dh/dx)^T f: force along x1 (N) and moment about x2 (N m) from the pad forces."""
    return -kinematics.ends_jacobian(geom, x2).T @ np.asarray(pad_forces, dtype=float)


def jacobian_rate(geom: Geometry, q, qdot, eps: float = 1e-6) -> np.ndarray:
    """Jdot qdot: the velocity-product term of Eq. (3.9), by central differences along qdot."""
    q, qdot = np.asarray(q, float), np.asarray(qdot, float)
    speed = np.linalg.norm(qdot)
    if speed == 0.0:
        return np.zeros(2)
    step = eps * qdot / speed
    dJ = (kinematics.jacobian(geom, *(q + step)) - kinematics.jacobian(geom, *(q - step))) / (2 * eps)
    return speed * dJ @ qdot


def actuator_forces(geom: Geometry, q, pad_forces, qdot=(0.0, 0.0), qddot=(0.0, 0.0),
                    head_mass: float = 0.0, head_inertia: float = 0.0) -> np.ndarray:
    """Nut forces tau (N, along +q1 and +q2) balancing the pad forces and the head's inertia (3.21).

    Parameters
    ----------
    q : (q1, q2) nut positions (m); qdot, qddot their rates.
    pad_forces : (f1, f2) normal contact forces (N), compression positive.
    head_mass, head_inertia : translating mass (kg) and moment of inertia about x2 (kg m^2).
    """
    q = np.asarray(q, float)
    x1, x2 = kinematics.forward(geom, *q)
    J = kinematics.jacobian(geom, *q, pose=(x1, x2))
    xddot = J @ np.asarray(qddot, float) + jacobian_rate(geom, q, qdot)
    M_x = np.diag([head_mass, head_inertia])
    Q_x = head_generalized_force(geom, x2, pad_forces)
    return -J.T @ (Q_x - M_x @ xddot)
