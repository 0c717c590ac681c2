"""The controller's input and output stages, as symbolic laws that Drake evaluates in C++.

``OperatingPoint`` latches, once at initialisation, the operating point the controller starts
from: the force measured and commanded there, the nut positions, the head pose and the pad
distances. Nothing of it runs after that (its outputs are its state).

``force_input_law``: sanitises the load-cell forces (a NaN or infinite sample is replaced by the
last good one and raises a fault), ramps the force reference from the force measured at the
operating point to the commanded one, and forms the force error E_f, its rate, and the force
change f from the operating point (the DOB's input).

``position_output_law``: turns the pad-distance correction dh (toward the wall, from the operating
point) into nut commands: the pose is clamped to the stroke and angle limits, the inverse
kinematics (3.3) gives the nuts, their step is limited to the drives' speed, and on a fault the
last safe command is held. Its status uses the codes of ``station.Status``. It also reports the
correction actually applied after the limits, which the DOB's Q filter takes as the plant input
(so the observer does not wind up when a limit is hit), and the shortfall (requested minus
applied correction, 0 while no limit holds), on which FTIC and the SMC hold their integrators
(conditional integration, ``impedance.windup_gate``).

States are kept relative to the operating point, so that their default (zero) is the state at
the start. The rows are named by ``FORCE_STATE`` and ``POSITION_STATE``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.symbolic import abs as sym_abs
from pydrake.symbolic import (
    asin,
    cos,
    if_then_else,
    logical_and,
    logical_not,
    logical_or,
    sin,
    sqrt,
)
from pydrake.symbolic import pow as sym_pow
from pydrake.systems.framework import LeafSystem

from ..expressions import clamp, is_finite
from ..physics import kinematics
from ..status import Status

OPERATING_POINT = {"force": ("f0", "target0"), "nuts": ("q0",), "pose": ("x0", "h0")}


class OperatingPoint(LeafSystem):
    """Latched once, at initialisation: force ``f0`` measured (NaN read as 0) and ``target0``
    commanded (output ``force``), nut positions ``q0`` (``nuts``), head pose ``x0`` = (x1, x2) and pad
    distances ``h0`` from the exact forward kinematics (``pose``). Refuses non-finite nut positions."""

    def __init__(self, geom):
        super().__init__()
        self._geom = geom
        self._reference = self.DeclareVectorInputPort("force_reference", 2)
        self._measured = self.DeclareVectorInputPort("force_measured", 2)
        self._position = self.DeclareVectorInputPort("position_measured", 2)
        self._groups = {name: self.DeclareDiscreteState(2 * len(rows)) for name, rows in OPERATING_POINT.items()}
        for name, group in self._groups.items():
            self.DeclareStateOutputPort(name, group)
        self.DeclareInitializationDiscreteUpdateEvent(self.Latch)

    def Latch(self, context, state):
        f = [v if math.isfinite(v) else 0.0 for v in self._measured.Eval(context).tolist()]
        target = self._reference.Eval(context).tolist()
        q = self._position.Eval(context)
        if not np.all(np.isfinite(q)):
            raise RuntimeError(f"controller started with non-finite nut positions {q}")
        x = kinematics.forward(self._geom, *q)
        h = kinematics.ends_from_pose(self._geom, *x)
        values = {"force": f + target, "nuts": q.tolist(), "pose": list(x) + list(h)}
        for name, group in self._groups.items():
            state.get_mutable_vector(group).SetFromVector(values[name])


FORCE_STATE = {"reference": slice(0, 2), "force": slice(2, 4), "error": slice(4, 6), "error_rate": slice(6, 8),
               "fault": slice(8, 9)}


def force_input_law(x, target, measured, hold, f0, target0, period: float, ramp_rate: float):
    """(next state, outputs) of the force stage. State (``FORCE_STATE``, relative to the operating
    point): reference - f0, last good force - f0, E_f - (target0 - f0), dE_f/dt, fault.

    Outputs (state-based): ``error`` E_f, ``error_rate``, ``force_change`` f - f0, ``fault``.
    Held (``hold`` > 0.5, by the safety supervisor): no force error reaches FTIC or SMC; the DOB
    keeps seeing the force change, and the reference restarts from the force measured when
    released (then ramps)."""
    ref, force, err = x[0:2], x[2:4], x[4:6]
    offset = [target0[i] - f0[i] for i in range(2)]
    good = [is_finite(m) for m in measured]
    new_force = [if_then_else(good[i], measured[i] - f0[i], force[i]) for i in range(2)]
    fault = if_then_else(logical_and(*good), 0.0, float(Status.NONFINITE))
    step = ramp_rate * period
    ramped = [if_then_else(is_finite(target[i]), ref[i] + clamp(target[i] - f0[i] - ref[i], -step, step), ref[i])
              for i in range(2)]
    new_err = [ramped[i] - new_force[i] - offset[i] for i in range(2)]
    held = hold > 0.5
    update = ([if_then_else(held, new_force[i], ramped[i]) for i in range(2)] + new_force
              + [if_then_else(held, -offset[i], new_err[i]) for i in range(2)]
              + [if_then_else(held, 0.0, (new_err[i] - err[i]) / period) for i in range(2)] + [fault])
    outputs = {"error": [offset[i] + err[i] for i in range(2)], "error_rate": list(x[6:8]),
               "force_change": list(force), "fault": [x[8]]}
    return np.array(update), outputs


POSITION_STATE = {"position_command": slice(0, 2), "pose": slice(2, 4), "applied_correction": slice(4, 6),
                  "shortfall": slice(6, 8), "status": slice(8, 9)}


def _forward_newton(geom, q, guess):
    """One Newton step on the loop constraints (3.1) for the head pose at nut positions ``q`` from
    ``guess`` (x1, x2). From the pose of the last command, at most one speed-limited step away, its
    error is below 1e-9 m (tested against ``kinematics.forward``)."""
    x1, x2 = guess
    s, c, b, l = sin(x2), cos(x2), geom.b, geom.l
    g1 = sym_pow(x1 + q[0] * s, 2) + sym_pow(q[0] * c - b, 2) - l * l
    g2 = sym_pow(x1 - q[1] * s, 2) + sym_pow(b - q[1] * c, 2) - l * l
    a11, a12 = 2 * (x1 + q[0] * s), 2 * q[0] * (x1 * c + b * s)
    a21, a22 = 2 * (x1 - q[1] * s), 2 * q[1] * (b * s - x1 * c)
    det = a11 * a22 - a12 * a21
    return x1 - (a22 * g1 - a12 * g2) / det, x2 - (a11 * g2 - a21 * g1) / det


POSE_ROWS = {"correction": slice(0, 2), "x1": slice(2, 3), "sin_x2": slice(3, 4), "clamped": slice(4, 5)}


def _with_target(pose_rows: dict) -> dict:
    """``pose_rows`` with the two nut targets inserted after the correction (``inverse_kinematics_law``)."""
    after = pose_rows["correction"].stop
    moved = {k: slice(r.start + 2, r.stop + 2) if r.start >= after else r for k, r in pose_rows.items()}
    return {"correction": moved.pop("correction"), "target": slice(after, after + 2), **moved}


TARGET_ROWS = _with_target(POSE_ROWS)


def position_pose_law(correction, h0, geom):
    """Outputs (``POSE_ROWS``) of the position stage's first step: the pose for the pad distances
    h0 + ``correction`` clamped to the stroke and angle limits, as (x1, sin x2), and whether a limit
    clamped it."""
    g = geom
    h1, h2 = h0[0] + correction[0], h0[1] + correction[1]
    mid = 0.5 * (h1 + h2)
    ratio = (h1 - h2) / (2 * g.d)
    ratio = if_then_else(sym_abs(ratio) < 1.0, ratio, 0.0)    # pads further apart than the head: level
    s_max = math.sin(g.x2_max)
    x1c = clamp(mid, g.x1_min, g.x1_max)
    sin_c = clamp(ratio, -s_max, s_max)
    clamped = if_then_else(logical_or(mid < g.x1_min, mid > g.x1_max, sym_abs(ratio) > s_max), 1.0, 0.0)
    return list(correction) + [x1c, sin_c, clamped]


def inverse_kinematics_law(pose_rows, geom):
    """Outputs (``TARGET_ROWS``) of the position stage's second step: the rows of ``POSE_ROWS``
    with the nut positions that reach the pose (inverse kinematics, Eq. 3.3) inserted. Apart from
    ``position_pose_law`` because Drake evaluates an expression tree without sharing its common
    terms: composed, the clamped pose was evaluated about 15 times a step (916 nodes against 326)."""
    g = geom
    x1c, sin_c = pose_rows[POSE_ROWS["x1"]][0], pose_rows[POSE_ROWS["sin_x2"]][0]
    cos_c = sqrt(1.0 - sym_pow(sin_c, 2))
    r = g.l ** 2 - g.b ** 2 - sym_pow(x1c, 2)
    p1, p2 = x1c * sin_c - g.b * cos_c, x1c * sin_c + g.b * cos_c
    target = [-p1 + sqrt(sym_pow(p1, 2) + r), p2 + sqrt(sym_pow(p2, 2) + r)]
    rows = list(pose_rows)
    return rows[POSE_ROWS["correction"]] + target + rows[POSE_ROWS["correction"].stop:]


def position_output_law(x, u, q_measured, hold, fault, q0, x0, h0, geom, period: float, max_nut_speed: float):
    """Next state of the stateful half of the position stage: ``u`` holds the rows of
    ``TARGET_ROWS`` (``inverse_kinematics_law``). State (``POSITION_STATE``, relative to the operating
    point): nut command - q0, head pose of that command - x0, applied correction, shortfall, status."""
    g = geom
    step = max_nut_speed * period
    correction, target = u[0:2], u[2:4]
    x1c, sin_c, clamped = u[4], u[5], u[6] > 0.5
    last = [q0[i] + x[i] for i in range(2)]
    last_pose = [x0[i] + x[2 + i] for i in range(2)]

    # Normal: the speed limit; the pose actually commanded is the clamped one or (speed-limited)
    # one Newton step from the pose of the last command.
    move = [target[i] - last[i] for i in range(2)]
    q = [last[i] + clamp(move[i], -step, step) for i in range(2)]
    rate_limited = logical_or(*[sym_abs(m) > step for m in move])
    newton = _forward_newton(g, q, last_pose)
    pose = [if_then_else(rate_limited, newton[0], x1c), if_then_else(rate_limited, newton[1], asin(sin_c))]
    limited = logical_or(clamped, rate_limited)
    ends = [pose[0] + g.d * sin(pose[1]), pose[0] - g.d * sin(pose[1])]
    applied = [if_then_else(limited, ends[i] - h0[i], correction[i]) for i in range(2)]
    shortfall = [if_then_else(limited, correction[i] - applied[i], 0.0) for i in range(2)]
    status = if_then_else(clamped, float(Status.LIMIT), 0.0)
    normal = [q[i] - q0[i] for i in range(2)] + [pose[i] - x0[i] for i in range(2)] + applied + shortfall + [status]

    # Fault (a NaN force, or a non-finite correction): hold the last safe command.
    finite = is_finite(*correction)
    faulted = logical_or(fault > 0.5, logical_not(finite))
    held_status = if_then_else(finite, fault, float(Status.NONFINITE))

    # Held by the safety supervisor, which moves the unit: follow the measured nuts, so that the
    # release is bumpless and the DOB sees the motion actually applied.
    followed = _forward_newton(g, q_measured, last_pose)
    follow = ([q_measured[i] - q0[i] for i in range(2)] + [followed[i] - x0[i] for i in range(2)]
              + [followed[0] + sign * g.d * sin(followed[1]) - h0[i] for i, sign in ((0, 1.0), (1, -1.0))]
              + [0.0, 0.0, x[8]])
    update = []
    for i in range(9):
        keep = held_status if i == 8 else x[i]
        update.append(if_then_else(hold > 0.5, follow[i], if_then_else(faulted, keep, normal[i])))
    return np.array(update)
