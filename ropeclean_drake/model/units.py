"""The conversions from the thesis's units (N, mm, rpm) to SI, written once.

The thesis gives gains and the nominal plant in N and mm: with x in metres a stiffness, damping or
mass per mm scales by 1000 (e.g. M = 1 N s^2/mm = 1000 kg); force-to-force gains are unchanged.
"""

from __future__ import annotations

import math

from . import thesis

MM_PER_M = 1000.0


def per_mm_to_per_m(value: float) -> float:
    """A quantity per mm (N/mm, N s/mm, N s^2/mm) in the same quantity per m."""
    return value * MM_PER_M


def rpm_to_rad_s(rpm: float) -> float:
    return rpm * 2.0 * math.pi / 60.0


def rad_s_to_rpm(omega: float) -> float:
    return omega * 60.0 / (2.0 * math.pi)


CONTACT_STIFFNESS = per_mm_to_per_m(thesis.CONTACT_STIFFNESS_N_PER_MM)   # N/m, ke of the contact
CONTACT_DAMPING = per_mm_to_per_m(thesis.CONTACT_DAMPING_NS_PER_MM)      # N s/m, be of the contact
