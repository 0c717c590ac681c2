"""Kinematics of Sec. 3.1 against itself, finite differences and the workspace limits."""

import math

import numpy as np
import pytest

from ropeclean_drake.physics import kinematics as k
from ropeclean_drake.physics.kinematics import Geometry
from conftest import workspace_grid


def test_forward_inverts_inverse_over_workspace(geom):
    worst = 0.0
    for x1, x2 in workspace_grid(geom):
        q1, q2 = k.inverse(geom, x1, x2)
        assert np.abs(k.constraint_residual(geom, x1, x2, q1, q2)).max() < 1e-12
        y1, y2 = k.forward(geom, q1, q2)
        worst = max(worst, abs(y1 - x1), abs(y2 - x2))
    assert worst < 1e-9


def test_jacobian_matches_central_differences(geom):
    eps = 1e-6
    for x1, x2 in workspace_grid(geom, 9):
        q = np.array(k.inverse(geom, x1, x2))
        J = k.jacobian(geom, *q)
        fd = np.column_stack([(np.array(k.forward(geom, *(q + eps * e))) - k.forward(geom, *(q - eps * e))) / (2 * eps)
                              for e in np.eye(2)])
        assert np.abs(J - fd).max() <= 1e-6 * np.abs(J).max()


def test_ends_jacobian_and_pose_maps(geom):
    x1, x2 = 0.3, math.radians(7)
    h = k.ends_from_pose(geom, x1, x2)
    assert np.allclose(k.pose_from_ends(geom, *h), (x1, x2), atol=1e-15)
    q = np.array(k.inverse(geom, x1, x2))
    eps = 1e-6
    fd = np.column_stack([(np.array(k.ends_from_nuts(geom, *(q + eps * e))) - k.ends_from_nuts(geom, *(q - eps * e))) / (2 * eps)
                          for e in np.eye(2)])
    assert np.allclose(k.ends_jacobian_q(geom, *q), fd, rtol=1e-6, atol=1e-9)


def test_taylor_forward_kinematics_is_exact_at_zero_angle_and_degrades_with_angle(geom):
    q = k.inverse(geom, 0.275, 0.0)
    h_exact = k.ends_from_pose(geom, 0.275, 0.0)
    assert np.allclose(k.forward_taylor(geom, *q), h_exact, atol=1e-12)
    err_small = abs(k.forward_taylor(geom, *k.inverse(geom, 0.275, math.radians(3)))[0]
                    - k.ends_from_pose(geom, 0.275, math.radians(3))[0])
    err_large = abs(k.forward_taylor(geom, *k.inverse(geom, 0.275, math.radians(9)))[0]
                    - k.ends_from_pose(geom, 0.275, math.radians(9))[0])
    assert 0 < err_small < err_large


def test_unreachable_pose_names_the_limit(geom):
    with pytest.raises(ValueError, match="x1_max"):
        k.inverse(geom, geom.x1_max + 0.01, 0.0)
    with pytest.raises(ValueError, match="x1_min"):
        k.inverse(geom, geom.x1_min - 0.01, 0.0)
    with pytest.raises(ValueError, match="x2_max"):
        k.inverse(geom, 0.3, math.radians(14))
    with pytest.raises(ValueError, match="not finite"):
        k.inverse(geom, float("nan"), 0.0)
    with pytest.raises(ValueError, match="head length"):
        k.pose_from_ends(geom, 0.0, 2.0)


def test_geometry_that_cannot_cover_the_workspace_is_refused():
    with pytest.raises(ValueError, match="reach"):
        Geometry(l=0.30)           # links too short for x1 = 0.35 m
    with pytest.raises(ValueError, match="singular"):
        Geometry(b=0.60, l=0.70)   # links within 5 deg of lying along the head
    with pytest.raises(ValueError, match="x1_min < x1_max"):
        Geometry(x1_min=0.3, x1_max=0.2)
    with pytest.raises(ValueError, match="positive"):
        Geometry(d=-1.0)


def test_default_geometry_keeps_links_away_from_singularities(geom):
    lo, hi = k.link_angle_range(geom, 15)
    assert geom.min_link_angle_deg <= lo < hi <= 90 - geom.min_link_angle_deg
    assert geom.x1_max - geom.x1_min == pytest.approx(0.150)  # stroke of Sec. 2.2.2
    assert geom.x2_max_deg == 13.0
