"""Virtual work (Sec. 3.2) against energy balance and finite differences."""

import numpy as np

from ropeclean_drake.physics import dynamics, kinematics as k


def test_static_actuator_forces_do_the_same_virtual_work_as_the_pads(geom):
    q = np.array(k.inverse(geom, 0.3, np.radians(5)))
    f = np.array([30.0, 20.0])
    tau = dynamics.actuator_forces(geom, q, f)
    dq = np.array([1e-7, -2e-7])
    dh = np.array(k.ends_from_nuts(geom, *(q + dq))) - k.ends_from_nuts(geom, *q)
    # The nuts' work equals the pads' work: tau . dq = f . dh (to first order).
    assert np.isclose(tau @ dq, f @ dh, rtol=1e-5)


def test_jacobian_rate_matches_second_difference(geom):
    q = np.array(k.inverse(geom, 0.27, np.radians(-4)))
    qdot = np.array([0.02, -0.01])
    dt = 1e-5
    x = lambda t: np.array(k.forward(geom, *(q + qdot * t)))
    xddot_fd = (x(dt) - 2 * x(0.0) + x(-dt)) / dt ** 2
    assert np.allclose(dynamics.jacobian_rate(geom, q, qdot), xddot_fd, rtol=1e-3, atol=1e-6)


def test_inertial_term_adds_mass_times_acceleration(geom):
    q = np.array(k.inverse(geom, 0.275, 0.0))
    qddot = np.array([0.1, 0.1])
    tau0 = dynamics.actuator_forces(geom, q, [0, 0])
    tau = dynamics.actuator_forces(geom, q, [0, 0], qddot=qddot, head_mass=10.0, head_inertia=2.5)
    J = k.jacobian(geom, *q)
    assert np.allclose(tau - tau0, J.T @ np.diag([10.0, 2.5]) @ J @ qddot)
