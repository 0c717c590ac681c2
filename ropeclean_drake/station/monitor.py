"""Station health monitor: what a simulated station reports on ``station.status``."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from .status import Status


class StationMonitor(LeafSystem):
    """Status flags from the measured nut positions (2) and forces (2), sampled periodically.

    LIMIT when a nut leaves its travel [q_min, q_max] (the workspace's nut range), OVERLOAD
    above the load-cell capacity, NONFINITE on a NaN or infinite value. Flags latch: once
    raised they stay until the simulation is reset, as a drive fault does.
    """

    def __init__(self, q_range, force_capacity: float, period: float):
        super().__init__()
        self._q_lo, self._q_hi = (np.asarray(v, float).tolist() for v in q_range)
        self._capacity = force_capacity
        self.DeclareVectorInputPort("position", 2)
        self.DeclareVectorInputPort("force", 2)
        self._state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Check)
        self.DeclareStateOutputPort("status", self._state)

    def Check(self, context, discrete_state):
        # Plain floats: numpy's reductions cost ~5 us each on 2-vectors.
        q = self.get_input_port(0).Eval(context).tolist()
        f = self.get_input_port(1).Eval(context).tolist()
        code = int(context.get_discrete_state(self._state).GetAtIndex(0))
        if not all(math.isfinite(v) for v in q + f):
            code |= Status.NONFINITE
        else:
            if any(v < lo or v > hi for v, lo, hi in zip(q, self._q_lo, self._q_hi)):
                code |= Status.LIMIT
            if any(abs(v) > self._capacity for v in f):
                code |= Status.OVERLOAD
        discrete_state.get_mutable_vector(self._state).SetAtIndex(0, float(code))


def nut_travel(geom, margin: float = 0.002, n: int = 13):
    """(q_min, q_max) per nut over the workspace grid, widened by ``margin`` (m)."""
    from .. import kinematics
    qs = np.array([kinematics.inverse(geom, x1, x2)
                   for x1 in np.linspace(geom.x1_min, geom.x1_max, n)
                   for x2 in np.linspace(-geom.x2_max, geom.x2_max, n)])
    return qs.min(axis=0) - margin, qs.max(axis=0) + margin
