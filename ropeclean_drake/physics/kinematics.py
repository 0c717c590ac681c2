"""Kinematics of the 2-DOF parallel-link cleaning unit, thesis Sec. 3.1 (Eq. 3.1-3.8).

Coordinates (SI, thesis Fig. 3.1): the platform holds two link hinges at lateral offsets +b
(side 1, left) and -b (side 2, right). The head sits at distance ``x1`` from the platform along
the wall normal and is turned by ``x2`` (rad); its unit direction is e = (sin x2, cos x2). The
ball-screw nuts ride on the head at distances ``q1`` (towards side 1) and ``q2`` (towards
side 2) from its centre, and a link of length ``l`` joins each nut to its hinge:

    (x1 + q1 sin x2)^2 + (q1 cos x2 - b)^2 = l^2                            (3.1)
    (x1 - q2 sin x2)^2 + (b - q2 cos x2)^2 = l^2

The brush pads / load cells sit on the head at +-d; their distances along the wall normal are
h1 = x1 + d sin x2 and h2 = x1 - d sin x2 (Eq. 3.3, 3.4).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from ..config import ConfigError, load_dataclass

PACKAGE_DIR = Path(__file__).resolve().parent.parent
MODELS_DIR = PACKAGE_DIR.parent / "models"
if not MODELS_DIR.is_dir():  # installed as a wheel: models are shipped as package data
    MODELS_DIR = PACKAGE_DIR / "models"


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Dimensions and workspace of the unit (m, deg where named so).

    The defaults live in ``models/geometry.yaml``; ``Geometry.default()`` loads them. A geometry
    that cannot reach the whole workspace, or reaches it only near a singular link, is refused
    at construction with a ``ConfigError`` (a ``ValueError``) that says which corner fails.
    """

    b: float = 0.15
    l: float = 0.45
    d: float = 0.65
    lead: float = 0.01
    x1_min: float = 0.20
    x1_max: float = 0.35
    x2_max_deg: float = 13.0
    min_link_angle_deg: float = 10.0

    def __post_init__(self):
        for name in ("b", "l", "d", "lead"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"Geometry.{name} must be positive, got {getattr(self, name)}")
        if not 0 < self.x1_min < self.x1_max:
            raise ConfigError(f"Geometry needs 0 < x1_min < x1_max, got {self.x1_min}, {self.x1_max}")
        if not 0 <= self.x2_max_deg < 45:
            raise ConfigError(f"Geometry.x2_max_deg must be in [0, 45), got {self.x2_max_deg}")
        lo, hi = link_angle_range(self)
        margin = self.min_link_angle_deg
        if lo < margin or hi > 90 - margin:
            raise ConfigError(
                f"Geometry b={self.b}, l={self.l} cannot cover x1 in [{self.x1_min}, {self.x1_max}] m and "
                f"|x2| <= {self.x2_max_deg} deg: link angles from the head normal span "
                f"[{lo:.1f}, {hi:.1f}] deg, closer than {margin} deg to a singular link "
                f"(0 deg: link along the head normal, 90 deg: link along the head)")

    @property
    def x2_max(self) -> float:
        """Largest contact angle (rad)."""
        return math.radians(self.x2_max_deg)

    @staticmethod
    def default() -> "Geometry":
        return Geometry.from_yaml(MODELS_DIR / "geometry.yaml")

    @staticmethod
    def from_yaml(path_or_text) -> "Geometry":
        return load_dataclass(Geometry, path_or_text, "geometry")


def _workspace_grid(geom: Geometry, n: int = 9):
    for x1 in np.linspace(geom.x1_min, geom.x1_max, n):
        for x2 in np.linspace(-geom.x2_max, geom.x2_max, n):
            yield x1, x2


def link_angle_range(geom: Geometry, n: int = 9) -> tuple[float, float]:
    """Smallest and largest angle (deg) of either link from the head normal over the workspace.

    0 deg means the link is along the head normal (nut motion does not move the head: the
    constraint Jacobian in q is singular); 90 deg means the link lies along the head. Raises
    ``ValueError`` when a pose of the workspace is out of the links' reach.
    """
    angles = []
    for x1, x2 in _workspace_grid(geom, n):
        q1, q2 = _inverse_pose(geom, x1, x2)
        for link in link_vectors(geom, x1, x2, q1, q2):
            e = np.array([math.sin(x2), math.cos(x2)])
            n_head = np.array([math.cos(x2), -math.sin(x2)])
            angles.append(math.degrees(math.atan2(abs(link @ e), abs(link @ n_head))))
    return min(angles), max(angles)


def link_vectors(geom: Geometry, x1, x2, q1, q2):
    """Vectors from each hinge to its nut, in the platform frame (normal, lateral)."""
    s, c = math.sin(x2), math.cos(x2)
    return (np.array([x1 + q1 * s, q1 * c - geom.b]),
            np.array([x1 - q2 * s, -q2 * c + geom.b]))


def constraint_residual(geom: Geometry, x1, x2, q1, q2) -> np.ndarray:
    """Left-hand side minus right-hand side of Eq. (3.1), in m^2 (zero on the mechanism)."""
    s, c = math.sin(x2), math.cos(x2)
    return np.array([(x1 + q1 * s) ** 2 + (q1 * c - geom.b) ** 2 - geom.l ** 2,
                     (x1 - q2 * s) ** 2 + (geom.b - q2 * c) ** 2 - geom.l ** 2])


def ends_from_pose(geom: Geometry, x1, x2):
    """Pad distances (h1, h2) from the head pose (x1, x2), Eq. (3.4) last line."""
    return x1 + geom.d * math.sin(x2), x1 - geom.d * math.sin(x2)


def pose_from_ends(geom: Geometry, h1, h2):
    """Head pose (x1, x2) from the pad distances, Eq. (3.3) first line."""
    ratio = (h1 - h2) / (2 * geom.d)
    if abs(ratio) > 1:
        raise ValueError(f"pad distances h1={h1}, h2={h2} differ by more than the head length 2d={2 * geom.d}")
    return 0.5 * (h1 + h2), math.asin(ratio)


def check_pose(geom: Geometry, x1, x2, tol: float = 1e-9):
    """Raise ``ValueError`` naming the limit when (x1, x2) is outside the workspace."""
    if not (math.isfinite(x1) and math.isfinite(x2)):
        raise ValueError(f"pose is not finite: x1={x1}, x2={x2}")
    if x1 < geom.x1_min - tol:
        raise ValueError(f"x1={x1:.4f} m is below the stroke limit x1_min={geom.x1_min} m")
    if x1 > geom.x1_max + tol:
        raise ValueError(f"x1={x1:.4f} m is beyond the stroke limit x1_max={geom.x1_max} m")
    if abs(x2) > geom.x2_max + tol:
        raise ValueError(f"|x2|={math.degrees(abs(x2)):.2f} deg exceeds the angle limit "
                         f"x2_max={geom.x2_max_deg} deg")


def _inverse_pose(geom: Geometry, x1, x2):
    s, c = math.sin(x2), math.cos(x2)
    r = geom.l ** 2 - geom.b ** 2 - x1 ** 2
    p1 = x1 * s - geom.b * c
    p2 = x1 * s + geom.b * c
    disc1, disc2 = p1 * p1 + r, p2 * p2 + r
    if disc1 < 0 or disc2 < 0:
        raise ValueError(f"pose x1={x1:.4f} m, x2={math.degrees(x2):.2f} deg is out of the links' reach "
                         f"(b={geom.b}, l={geom.l})")
    return -p1 + math.sqrt(disc1), p2 + math.sqrt(disc2)


def inverse(geom: Geometry, x1, x2, check: bool = True):
    """Nut positions (q1, q2) for the head pose (x1, x2), Eq. (3.3).

    Raises ``ValueError`` naming the stroke or angle limit when the pose is outside the
    workspace (``check=False`` skips the workspace test, not the reach test).
    """
    if check:
        check_pose(geom, x1, x2)
    return _inverse_pose(geom, x1, x2)


def forward(geom: Geometry, q1, q2, tol: float = 1e-13):
    """Exact head pose (x1, x2) for nut positions (q1, q2): numeric solution of Eq. (3.1).

    The thesis notes there is no closed form (an 8th-order equation in cos x2). For each x2,
    side 1 fixes x1; side 2's residual is then a scalar function of x2, solved by Newton from the
    small-angle guess (``newton_x2``) or, where that wanders, by Brent's method on a bracket
    around the workspace, then polished by Newton on both equations (``polish_pose``).
    """
    if not (math.isfinite(q1) and math.isfinite(q2)):
        raise ValueError(f"nut positions are not finite: q1={q1}, q2={q2}")
    x2 = newton_x2(geom.b, geom.l, q1, q2, 2.0)
    if math.isnan(x2):
        x2 = _bracket_x2(geom, q1, q2, lambda a: side2_residual(geom.b, geom.l, q1, q2, a, 2.0))
    x1, x2 = polish_pose(geom.b, geom.l, q1, q2, x2, tol, 2.0)
    return float(x1), float(x2)


# The three below are plain float code, run as Python by ``forward`` and compiled as they are by
# the batched engine (``montecarlo.compiled``): one source, the same operations. ``two`` is the
# exponent 2 given at run time, so that a compiler keeps C's pow (x ** 2 in Python) and does not
# square instead, which differs in the last bit for about one value in a thousand.

def side2_residual(b, l, q1, q2, x2, two):
    """Side 2's constraint of Eq. (3.1) at side 1's x1 for the angle x2 (``constraint_residual``)."""
    s, c = math.sin(x2), math.cos(x2)
    l2 = math.pow(l, two)
    rad = l2 - math.pow(q1 * c - b, two)
    x1 = -q1 * s + math.sqrt(0.0 if 0.0 > rad else rad)
    return math.pow(x1 - q2 * s, two) + math.pow(b - q2 * c, two) - l2


def newton_x2(b, l, q1, q2, two):
    """Scalar Newton on side 2's residual from the small-angle guess; NaN if it wanders."""
    c1 = (q1 - b) / l
    c2 = (q2 - b) / l
    if abs(c1) >= 1 or abs(c2) >= 1:
        return math.nan
    x2 = l * (math.sqrt(1 - c1 * c1) - math.sqrt(1 - c2 * c2)) / (q1 + q2)
    h = 1e-7
    for _ in range(20):
        f = side2_residual(b, l, q1, q2, x2, two)
        if abs(f) < 1e-15:
            break
        df = (side2_residual(b, l, q1, q2, x2 + h, two) - side2_residual(b, l, q1, q2, x2 - h, two)) / (2 * h)
        if df == 0:
            return math.nan
        step = f / df
        x2 -= step
        if abs(x2) > math.radians(44.0):
            return math.nan
        if abs(step) < 1e-15:
            break
    return x2 if abs(side2_residual(b, l, q1, q2, x2, two)) < 1e-12 else math.nan


def polish_pose(b, l, q1, q2, x2, tol, two):
    """(x1, x2): side 1's x1 at x2, then Newton on both equations (``constraint_residual``,
    ``constraint_gradients``) until both are below ``tol``, at most three steps; the 2x2 solve
    as LAPACK's LU with partial pivoting computes it (``numpy.linalg.solve``, to the bit)."""
    s, c = math.sin(x2), math.cos(x2)
    l2 = math.pow(l, two)
    rad = l2 - math.pow(q1 * c - b, two)
    x1 = -q1 * s + math.sqrt(0.0 if 0.0 > rad else rad)
    for _ in range(3):
        s, c = math.sin(x2), math.cos(x2)
        g1 = math.pow(x1 + q1 * s, two) + math.pow(q1 * c - b, two) - l2
        g2 = math.pow(x1 - q2 * s, two) + math.pow(b - q2 * c, two) - l2
        if abs(g1) < tol and abs(g2) < tol:
            break
        a00, a01 = 2 * (x1 + q1 * s), 2 * (q1 * (x1 * c + b * s))
        a10, a11 = 2 * (x1 - q2 * s), 2 * (q2 * (b * s - x1 * c))
        b0, b1 = g1, g2
        if abs(a10) > abs(a00):
            a00, a01, a10, a11, b0, b1 = a10, a11, a00, a01, b1, b0
        m = a10 * (1.0 / a00)   # LAPACK scales the column by the pivot's reciprocal
        d2 = (b1 - m * b0) / (a11 - m * a01)
        d1 = (b0 - a01 * d2) / a00
        x1, x2 = x1 - d1, x2 - d2
    return x1, x2


def _bracket_x2(geom: Geometry, q1, q2, residual):
    """Robust fallback: bracket a sign change of side 2's residual over +-44 deg, then Brent."""
    grid = np.linspace(-math.radians(44.0), math.radians(44.0), 45)
    values = [residual(a) for a in grid]
    for a, b_, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:]):
        if fa == 0:
            return a
        if fa * fb < 0:
            return brentq(residual, a, b_, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    raise ValueError(f"nut positions q1={q1}, q2={q2} give no assembled pose of the unit")


def forward_taylor(geom: Geometry, q1, q2):
    """The thesis's approximate forward kinematics, Eq. (3.4), returning (h1, h2).

    With sin x2 ~ x2 and cos x2 ~ 1 the constraints give x1 + q1 x2 = l cos th1 and
    x1 - q2 x2 = l cos th2. The printed x1 = (q2 l cos th1 - q1 l cos th2)/(q1 + q2) has a sign
    slip; solving the two equations gives the '+' used here. Where |q - b| > l (large angles,
    where cos x2 ~ 1 no longer holds) the approximation has no solution: ``ValueError``.
    """
    for name, q in (("q1", q1), ("q2", q2)):
        if abs(q - geom.b) > geom.l:
            raise ValueError(f"Taylor forward kinematics (3.4) undefined: |{name} - b| = "
                             f"{abs(q - geom.b):.4f} m exceeds l = {geom.l} m")
    th1 = math.asin((q1 - geom.b) / geom.l)
    th2 = math.asin((q2 - geom.b) / geom.l)
    x2 = (geom.l * math.cos(th1) - geom.l * math.cos(th2)) / (q1 + q2)
    x1 = (q2 * geom.l * math.cos(th1) + q1 * geom.l * math.cos(th2)) / (q1 + q2)
    return x1 + geom.d * math.sin(x2), x1 - geom.d * math.sin(x2)


def constraint_gradients(geom: Geometry, x1, x2, q1, q2):
    """Partial derivatives (dg/dx, dg/dq) of the constraints g of Eq. (3.1).

    Up to a factor -2 on dg/dq and 2 on dg/dx these are J_x and J_q of Eq. (3.5)-(3.6):
    J_x xdot = J_q qdot.
    """
    s, c, b = math.sin(x2), math.cos(x2), geom.b
    gx = 2 * np.array([[x1 + q1 * s, q1 * (x1 * c + b * s)],
                       [x1 - q2 * s, q2 * (b * s - x1 * c)]])
    gq = 2 * np.array([[x1 * s + q1 - b * c, 0.0],
                       [0.0, q2 - x1 * s - b * c]])
    return gx, gq


def jacobian(geom: Geometry, q1, q2, pose=None) -> np.ndarray:
    """d(x1, x2)/d(q1, q2) at nut positions (q1, q2): J = J_x^-1 J_q of Eq. (3.7).

    Derived from the total derivative of Eq. (3.1): dg/dx dx + dg/dq dq = 0, so
    J = -(dg/dx)^-1 dg/dq. (The printed Eq. 3.6-3.8 carry slips; this is tested against
    central finite differences of ``forward``.) ``pose`` may pass a known (x1, x2).
    """
    x1, x2 = pose if pose is not None else forward(geom, q1, q2)
    gx, gq = constraint_gradients(geom, x1, x2, q1, q2)
    return -np.linalg.solve(gx, gq)


def ends_jacobian(geom: Geometry, x2) -> np.ndarray:
    """d(h1, h2)/d(x1, x2) at angle x2."""
    dc = geom.d * math.cos(x2)
    return np.array([[1.0, dc], [1.0, -dc]])


def ends_jacobian_q(geom: Geometry, q1, q2, pose=None) -> np.ndarray:
    """d(h1, h2)/d(q1, q2): how the pad distances move with the nuts."""
    x1, x2 = pose if pose is not None else forward(geom, q1, q2)
    return ends_jacobian(geom, x2) @ jacobian(geom, q1, q2, (x1, x2))


def nuts_from_ends(geom: Geometry, h1, h2, check: bool = True):
    """Nut positions for pad distances (h1, h2): pose_from_ends then inverse."""
    x1, x2 = pose_from_ends(geom, h1, h2)
    return inverse(geom, x1, x2, check=check)


def ends_from_nuts(geom: Geometry, q1, q2):
    """Pad distances for nut positions: forward then ends_from_pose."""
    return ends_from_pose(geom, *forward(geom, q1, q2))


def nut_travel(geom, margin: float = 0.002, n: int = 13):
    """(q_min, q_max) per nut over the workspace grid, widened by ``margin`` (m)."""
    qs = np.array([inverse(geom, x1, x2)
                   for x1 in np.linspace(geom.x1_min, geom.x1_max, n)
                   for x2 in np.linspace(-geom.x2_max, geom.x2_max, n)])
    return qs.min(axis=0) - margin, qs.max(axis=0) + margin
