"""Disturbance observer (DOB), Sec. 4.2.1, Eq. (4.21), (4.25), Fig. 4.20.

With the plant u_t -> f modelled as Pn (Eq. 4.23) and a lumped input disturbance d,

    d_hat = Q (Pn^-1 f - u_t),     u_t = u - d_hat,

where Q (Eq. 4.25, order 4, relative degree 3, Butterworth or binomial coefficients, cut-off fc)
makes Q and Q Pn^-1 proper. Both filters are discrete C++ LinearSystems (zero-order-hold
discretisation keeps them strictly proper, so the loop u_t -> Q -> d_hat has no algebraic loop).
Positions in the unit's convention (toward the wall), relative to the operating point where the
controller started; f is the force change from that point.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import control
import numpy as np
from pydrake.systems.primitives import LinearSystem

from ..analysis.loops import Q_COEFFICIENTS, nominal_plant, q_filter
from ..config import ConfigError


@dataclasses.dataclass
class DobConfig:
    cutoff_hz: float = 2.0
    kind: Literal["butterworth", "binomial"] = "butterworth"
    max_estimate: float = 0.10   # m: |d_hat| bound, the platform's adjusting range (Sec. 5.1)

    def __post_init__(self):
        if not self.cutoff_hz > 0:
            raise ConfigError(f"dob.cutoff_hz must be positive, got {self.cutoff_hz}")
        if self.kind not in Q_COEFFICIENTS:
            raise ConfigError(f"dob.kind must be one of {sorted(Q_COEFFICIENTS)}")
        if not self.max_estimate > 0:
            raise ConfigError(f"dob.max_estimate must be positive, got {self.max_estimate}")


def _discrete_two_channel(tf: control.TransferFunction, period: float) -> LinearSystem:
    ss = control.c2d(control.ss(tf), period, method="zoh")
    A, B, C, D = (np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D))
    if np.any(np.abs(D) > 1e-12):
        raise ValueError("DOB filter must be strictly proper after discretisation")
    return LinearSystem(np.kron(np.eye(2), A), np.kron(np.eye(2), B), np.kron(np.eye(2), C),
                        np.zeros((2, 2)), period)


def dob_filters(config: DobConfig, period: float):
    """(Q, Q Pn^-1) as two-channel discrete LinearSystems: inputs u_t (m) and f (N), outputs m."""
    Q = q_filter(config.cutoff_hz, config.kind)
    Q_pn_inv = control.minreal(Q / nominal_plant(), verbose=False)
    return _discrete_two_channel(Q, period), _discrete_two_channel(Q_pn_inv, period)
