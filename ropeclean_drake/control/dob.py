"""Disturbance observer (DOB), Sec. 4.2.1, Eq. (4.21), (4.25), Fig. 4.20.

With the plant u_t -> f modelled as Pn (Eq. 4.23) and a lumped input disturbance d,

    d_hat = Q (Pn^-1 f - u_t),     u_t = u - d_hat,

where Q (Eq. 4.25, order 4, relative degree 3, Butterworth or binomial coefficients, cut-off fc)
makes Q and Q Pn^-1 proper. Sampled, the controller sees f_k = z^-n Pn_d(z) (u_t + d)_k, with
Pn_d the zero-order-hold equivalent of Pn (the drive holds each command for one period) and n
whole periods between the controller's applied command and its force sample beyond Pn_d's own
step (``delay_steps``; n = 2 on the simulated stations: the load-cell sample and the controller's
force stage). Measured on the linear station (= Pn) with a 2 Hz force reference and no
disturbance, |d_hat| / |u_t| is 5e-5 with n = 2, against 0.9 % with n = 3 and 1.8 % with no
alignment (n = 0, a plain c2d of Q Pn^-1). The observer is therefore discretised as

    d_hat = Q_d (Pn_d^-1 f - z^-n u_t)  =  Q_d z^-n d       when the plant is Pn,

with Q_d the ZOH equivalent of Q: both branches see the same delay, so the estimate has no
residual from misaligned samples.
Q_d Pn_d^-1 is biproper (its feed-through reads f, a discrete state of the force stage, so no
algebraic loop); Q_d z^-n is strictly proper. Both are discrete C++ LinearSystems. Positions in
the unit's convention (toward the wall), relative to the operating point where the controller
started; f is the force change from that point.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg
import scipy.signal
from pydrake.systems.primitives import AffineSystem, LinearSystem

from ..model.dob import DobConfig
from ..model.loops import nominal_plant, q_filter


def _two_channel(tf_d: control.TransferFunction, period: float) -> LinearSystem:
    ss = control.ss(tf_d)
    A, B, C, D = (np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D))
    return LinearSystem(np.kron(np.eye(2), A), np.kron(np.eye(2), B), np.kron(np.eye(2), C),
                        np.kron(np.eye(2), D), period)


def discrete_filters(config: DobConfig, period: float):
    """(Q_d z^-n, Q_d Pn_d^-1) as discrete python-control transfer functions (m -> m, N -> m)."""
    Q_d = control.c2d(q_filter(config.cutoff_hz, config.kind), period, method="zoh")
    Pn_d = control.c2d(nominal_plant(), period, method="zoh")
    delay = control.tf([1.0], [1.0] + [0.0] * config.delay_steps, period)
    Q_pn_inv = control.minreal(Q_d / Pn_d, verbose=False)
    return Q_d * delay, Q_pn_inv


def dob_filters(config: DobConfig, period: float):
    """(Q z^-n, Q Pn^-1) as two-channel discrete LinearSystems: inputs u_t (m) and f (N), outputs m."""
    q_delayed, q_pn_inv = discrete_filters(config, period)
    return _two_channel(q_delayed, period), _two_channel(q_pn_inv, period)


def dob_estimator_matrices(config: DobConfig, period: float) -> tuple:
    """(A, B, f0, C, D, y0) of the observer's linear part for both sides (``dob_filters`` side by
    side): input [f (2, N), u_t (2, m)], output Q_d Pn_d^-1 f - Q_d z^-n u_t (2, m), the estimate
    before its bound; x' = A x + B u + f0, y = C x + D u + y0."""
    q_delayed, q_pn_inv = dob_filters(config, period)
    A = scipy.linalg.block_diag(q_pn_inv.A(), q_delayed.A())
    B = scipy.linalg.block_diag(q_pn_inv.B(), q_delayed.B())
    C = np.hstack([q_pn_inv.C(), -q_delayed.C()])
    D = np.hstack([q_pn_inv.D(), -q_delayed.D()])
    return A, B, np.zeros(A.shape[0]), C, D, np.zeros(2)


def dob_estimator_system(config: DobConfig, period: float) -> AffineSystem:
    """``dob_estimator_matrices`` as one discrete C++ ``AffineSystem``."""
    return AffineSystem(*dob_estimator_matrices(config, period), period)


def lumped_disturbance(force_change, applied, period: float, delay_steps: int = 2) -> np.ndarray:
    """The true lumped input disturbance d of the DOB's model, from a run's logs (offline).

    ``force_change`` (N, 2): noiseless force change from the operating point; ``applied`` (N, 2):
    the applied correction u_t (m), both sampled at ``period`` as the controller sees them. From
    f = z^-n Pn_d (u_t + d): d_{k-n} = Pn_d^-1 f_k - u_{k-n}; Pn_d^-1 is improper (one step
    ahead), which offline is a shift. Returns d aligned with ``applied`` (the last n + 1 samples NaN)."""
    Pn_d = control.c2d(nominal_plant(), period, method="zoh")
    num, den = np.ravel(Pn_d.num[0][0]), np.ravel(Pn_d.den[0][0])   # (b1 z + b0) / (z^2 + a1 z + a0)
    f = np.asarray(force_change, float)
    u = np.asarray(applied, float)
    # Pn_d^-1 = z (1 + a1 z^-1 + a0 z^-2) / (b1 + b0 z^-1): filter, then advance one step.
    inv = scipy.signal.lfilter(den, num, f, axis=0)
    d = np.full_like(u, np.nan)
    shift = delay_steps + 1
    d[:len(u) - shift] = inv[shift:] - u[:len(u) - shift]
    return d


def dob_error_stats(error, bound=None) -> dict:
    """p95, p99 and max of |d - d_hat| (m) over the finite samples of ``error``; with ``bound``
    (a switching gain, m) also the share of samples within it (``premise_held``)."""
    err = np.abs(np.asarray(error, float))
    err = err[np.isfinite(err)]
    out = {"dob_error_p95": float(np.percentile(err, 95)), "dob_error_p99": float(np.percentile(err, 99)),
           "dob_error_max": float(err.max())}
    if bound is not None:
        out["premise_held"] = float((err <= bound).mean())
    return out
