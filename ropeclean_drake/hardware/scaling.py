"""Unit conversions and sensor calibrations of the bench (data in ``hardware/bench.yaml``)."""

from __future__ import annotations

import math

import numpy as np


class ScrewEncoder:
    """Ball-screw nut position and EPOS2 counts: q = counts / (4 pulses gear) * lead.

    Velocity: the EPOS2 reports the motor speed in rpm (0x606C); nut speed = rpm / 60 / gear * lead.
    """

    def __init__(self, pulses: int, gear_ratio: float, lead: float):
        self.counts_per_metre = 4.0 * pulses * gear_ratio / lead
        self.rpm_per_metre_per_s = 60.0 * gear_ratio / lead

    def to_counts(self, q: float) -> int:
        if not math.isfinite(q):
            raise ValueError(f"nut position is not finite: {q}")
        return int(round(q * self.counts_per_metre))

    def to_metres(self, counts: int) -> float:
        return counts / self.counts_per_metre

    def velocity(self, rpm: int) -> float:
        return rpm / self.rpm_per_metre_per_s

    def to_rpm(self, v: float) -> int:
        return int(round(v * self.rpm_per_metre_per_s))


def ir_distance(volts, k, v0, valid_range):
    """SHARP GP2Y0A21 curve d = k / (V - v0) per sensor; NaN outside the valid range."""
    volts = np.asarray(volts, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.asarray(k, float) / (volts - np.asarray(v0, float))
    lo, hi = valid_range
    return np.where((d >= lo) & (d <= hi) & np.isfinite(d), d, np.nan)


def ir_volts(distance, k, v0):
    """Inverse of ``ir_distance`` (what the emulated sensor sends)."""
    return np.asarray(k, float) / np.asarray(distance, float) + np.asarray(v0, float)
