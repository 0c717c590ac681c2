"""The controller's input and output stages (Python, at the control period).

``ForceInput``: sanitises the load-cell forces (a NaN or infinite sample is replaced by the last
good one and raises a fault), latches the operating point at the first sample, ramps the force
reference from the force measured there to the commanded one, and forms the force error E_f,
its rate, and the force change f from the operating point (the DOB's input).

``PositionOutput``: turns the pad-distance correction dh (toward the wall, from the pose latched
at the first sample) into nut commands: the pose is clamped to the stroke and angle limits, the
inverse kinematics (3.3) gives the nuts, their step is limited to the drives' speed, and on a
fault the last safe command is held. Its status uses the codes of ``station.Status``. It also
reports the correction actually applied after the limits, which the DOB's Q filter takes as the
plant input (so the observer does not wind up when a limit is hit), and the shortfall (requested
minus applied correction, 0 while no limit holds), on which FTIC and the SMC hold their
integrators (conditional integration, ``impedance.windup_gate``).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from .. import kinematics
from ..station.status import Status


FORCE_STATE = {"reference": slice(0, 2), "force": slice(2, 4), "start": slice(4, 6), "error": slice(6, 8),
               "error_rate": slice(8, 10), "force_change": slice(10, 12), "fault": slice(12, 13)}


class ForceInput(LeafSystem):
    """State (one vector, exported whole as ``state``; see FORCE_STATE for its rows)."""

    def __init__(self, period: float, ramp_rate: float):
        super().__init__()
        self._T = period
        self._rate = ramp_rate
        self._reference = self.DeclareVectorInputPort("force_reference", 2)
        self._measured = self.DeclareVectorInputPort("force_measured", 2)
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self._state = self.DeclareDiscreteState(13)
        self.DeclareInitializationDiscreteUpdateEvent(self.Latch)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("state", self._state)

    def Latch(self, context, state):
        f = [v if math.isfinite(v) else 0.0 for v in self._measured.Eval(context).tolist()]
        ref = self._reference.Eval(context).tolist()
        state.get_mutable_vector(self._state).SetFromVector(
            f + f + f + [ref[0] - f[0], ref[1] - f[1]] + [0.0] * 4 + [0.0])

    def Update(self, context, state):
        target = self._reference.Eval(context).tolist()
        raw = self._measured.Eval(context).tolist()
        x = context.get_discrete_state(self._state).get_value().tolist()
        ref, last, start, old = x[0:2], x[2:4], x[4:6], x[6:8]
        fault = 0.0
        force = []
        for v, prev in zip(raw, last):
            if math.isfinite(v):
                force.append(v)
            else:
                force.append(prev)
                fault = float(Status.NONFINITE)
        if self._hold.Eval(context)[0] > 0.5:
            # Held by the safety supervisor: no force error reaches FTIC or SMC; the DOB keeps
            # seeing the force change (with the applied motion, so its estimate stays true), and
            # the reference restarts from the force measured when released (then ramps).
            change = [force[0] - start[0], force[1] - start[1]]
            state.get_mutable_vector(self._state).SetFromVector(
                force + force + start + [0.0, 0.0, 0.0, 0.0] + change + [fault])
            return
        step = self._rate * self._T
        ref = [r + max(-step, min(step, t - r)) if math.isfinite(t) else r for r, t in zip(ref, target)]
        error = [ref[0] - force[0], ref[1] - force[1]]
        rate = [(error[0] - old[0]) / self._T, (error[1] - old[1]) / self._T]
        change = [force[0] - start[0], force[1] - start[1]]
        state.get_mutable_vector(self._state).SetFromVector(ref + force + start + error + rate + change + [fault])


POSITION_STATE = {"h0": slice(0, 2), "position_command": slice(2, 4), "applied_correction": slice(4, 6),
                  "shortfall": slice(6, 8), "status": slice(8, 9)}
_STATUS = POSITION_STATE["status"].start


class PositionOutput(LeafSystem):
    """State (one vector, exported whole as ``state``; see POSITION_STATE for its rows)."""

    def __init__(self, geom, period: float, max_nut_speed: float):
        super().__init__()
        self._geom = geom
        self._step = max_nut_speed * period
        self._correction = self.DeclareVectorInputPort("correction", 2)
        self._measured = self.DeclareVectorInputPort("position_measured", 2)
        self._fault = self.DeclareVectorInputPort("fault", 1)
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self._state = self.DeclareDiscreteState(_STATUS + 1)
        self.DeclareInitializationDiscreteUpdateEvent(self.Latch)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("state", self._state)

    def Latch(self, context, state):
        q = self._measured.Eval(context)
        if not np.all(np.isfinite(q)):
            raise RuntimeError(f"controller started with non-finite nut positions {q}")
        h0 = list(kinematics.ends_from_nuts(self._geom, *q))
        state.get_mutable_vector(self._state).SetFromVector(h0 + q.tolist() + [0.0] * 4 + [0.0])

    def Update(self, context, state):
        g = self._geom
        x = context.get_discrete_state(self._state).get_value().tolist()
        h0, last, applied, short = x[0:2], x[2:4], x[4:6], x[6:8]
        if self._hold.Eval(context)[0] > 0.5:
            # Held by the safety supervisor, which moves the unit: follow the measured nuts, so
            # the release is bumpless and the DOB sees the motion actually applied.
            h0 = context.get_discrete_state(self._state).get_value()[0:2].tolist()
            q = self._measured.Eval(context).tolist()
            try:
                h = kinematics.ends_from_nuts(self._geom, *q)
            except ValueError:
                return
            state.get_mutable_vector(self._state).SetFromVector(
                h0 + q + [h[0] - h0[0], h[1] - h0[1]] + [0.0, 0.0] + [x[_STATUS]])
            return
        status = int(self._fault.Eval(context)[0])
        dh = self._correction.Eval(context).tolist()
        finite = all(math.isfinite(v) for v in dh)
        if status or not finite:
            status |= 0 if finite else Status.NONFINITE
            state.get_mutable_vector(self._state).SetFromVector(h0 + last + applied + short + [float(status)])
            return  # hold the last safe command
        h1, h2 = h0[0] + dh[0], h0[1] + dh[1]
        x1, x2 = kinematics.pose_from_ends(g, h1, h2) if abs(h1 - h2) < 2 * g.d else (0.5 * (h1 + h2), 0.0)
        x1c = min(max(x1, g.x1_min), g.x1_max)
        x2c = min(max(x2, -g.x2_max), g.x2_max)
        limited = (x1c, x2c) != (x1, x2)
        if limited:
            status |= Status.LIMIT
        q_target = kinematics.inverse(g, x1c, x2c, check=False)
        q = []
        for v, p in zip(q_target, last):
            if abs(v - p) > self._step:
                v = p + math.copysign(self._step, v - p)
                limited = True
            q.append(v)
        short = [0.0, 0.0]
        if limited:   # the DOB sees what was applied, not what was asked (anti-windup)
            hq = kinematics.ends_from_nuts(g, *q)
            short = [dh[0] - (hq[0] - h0[0]), dh[1] - (hq[1] - h0[1])]
            dh = [hq[0] - h0[0], hq[1] - h0[1]]
        state.get_mutable_vector(self._state).SetFromVector(h0 + q + dh + short + [float(status)])
