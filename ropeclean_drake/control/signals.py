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
plant input (so the observer does not wind up when a limit is hit).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from .. import kinematics
from ..station.status import Status


class ForceInput(LeafSystem):
    def __init__(self, period: float, ramp_rate: float):
        super().__init__()
        self._T = period
        self._rate = ramp_rate
        self.DeclareVectorInputPort("force_reference", 2)
        self.DeclareVectorInputPort("force_measured", 2)
        self._ref = self.DeclareDiscreteState(2)
        self._force = self.DeclareDiscreteState(2)
        self._start = self.DeclareDiscreteState(2)
        self._error = self.DeclareDiscreteState(6)     # [E (2), Edot (2), f (2)]
        self._fault = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self.Latch)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("errors", self._error)
        self.DeclareStateOutputPort("fault", self._fault)

    def Latch(self, context, state):
        f = self.get_input_port(1).Eval(context).tolist()
        f = [v if math.isfinite(v) else 0.0 for v in f]
        for index, value in ((self._ref, f), (self._force, f), (self._start, f)):
            state.get_mutable_vector(index).SetFromVector(value)
        ref = self.get_input_port(0).Eval(context).tolist()
        state.get_mutable_vector(self._error).SetFromVector([ref[0] - f[0], ref[1] - f[1], 0, 0, 0, 0])

    def Update(self, context, state):
        target = self.get_input_port(0).Eval(context).tolist()
        raw = self.get_input_port(1).Eval(context).tolist()
        last = context.get_discrete_state(self._force).get_value().tolist()
        ref = context.get_discrete_state(self._ref).get_value().tolist()
        start = context.get_discrete_state(self._start).get_value().tolist()
        old = context.get_discrete_state(self._error).get_value().tolist()
        fault = 0.0
        force = []
        for v, prev in zip(raw, last):
            if math.isfinite(v):
                force.append(v)
            else:
                force.append(prev)
                fault = float(Status.NONFINITE)
        step = self._rate * self._T
        ref = [r + max(-step, min(step, t - r)) if math.isfinite(t) else r for r, t in zip(ref, target)]
        error = [r - f for r, f in zip(ref, force)]
        rate = [(e - eo) / self._T for e, eo in zip(error, old[:2])]
        state.get_mutable_vector(self._ref).SetFromVector(ref)
        state.get_mutable_vector(self._force).SetFromVector(force)
        state.get_mutable_vector(self._error).SetFromVector(error + rate + [f - s for f, s in zip(force, start)])
        state.get_mutable_vector(self._fault).SetFromVector([fault])


class PositionOutput(LeafSystem):
    def __init__(self, geom, period: float, max_nut_speed: float):
        super().__init__()
        self._geom = geom
        self._step = max_nut_speed * period
        self.DeclareVectorInputPort("correction", 2)
        self.DeclareVectorInputPort("position_measured", 2)
        self.DeclareVectorInputPort("fault", 1)
        self._h0 = self.DeclareDiscreteState(2)
        self._cmd = self.DeclareDiscreteState(2)
        self._applied = self.DeclareDiscreteState(2)
        self._status = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self.Latch)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("position_command", self._cmd)
        self.DeclareStateOutputPort("status", self._status)
        self.DeclareStateOutputPort("applied_correction", self._applied)

    def Latch(self, context, state):
        q = self.get_input_port(1).Eval(context)
        if not np.all(np.isfinite(q)):
            raise RuntimeError(f"controller started with non-finite nut positions {q}")
        state.get_mutable_vector(self._h0).SetFromVector(kinematics.ends_from_nuts(self._geom, *q))
        state.get_mutable_vector(self._cmd).SetFromVector(q)

    def Update(self, context, state):
        g = self._geom
        last = context.get_discrete_state(self._cmd).get_value().tolist()
        status = int(self.get_input_port(2).Eval(context)[0])
        dh = self.get_input_port(0).Eval(context).tolist()
        if status or not all(math.isfinite(v) for v in dh):
            status |= Status.NONFINITE if not all(math.isfinite(v) for v in dh) else 0
            state.get_mutable_vector(self._status).SetFromVector([float(status)])
            return  # hold the last safe command
        h0 = context.get_discrete_state(self._h0).get_value()
        x1, x2 = kinematics.pose_from_ends(g, h0[0] + dh[0], h0[1] + dh[1]) \
            if abs(h0[0] + dh[0] - h0[1] - dh[1]) < 2 * g.d else (0.5 * (h0[0] + h0[1]), 0.0)
        x1c = min(max(x1, g.x1_min), g.x1_max)
        x2c = min(max(x2, -g.x2_max), g.x2_max)
        if (x1c, x2c) != (x1, x2):
            status |= Status.LIMIT
        q = kinematics.inverse(g, x1c, x2c, check=False)
        q = [p + max(-self._step, min(self._step, v - p)) for v, p in zip(q, last)]
        state.get_mutable_vector(self._cmd).SetFromVector(q)
        if q != [float(v) for v in kinematics.inverse(g, x1c, x2c, check=False)] or status & Status.LIMIT:
            h = kinematics.ends_from_nuts(g, *q)
            dh = [h[0] - h0[0], h[1] - h0[1]]
        state.get_mutable_vector(self._applied).SetFromVector(dh)
        state.get_mutable_vector(self._status).SetFromVector([float(status)])
