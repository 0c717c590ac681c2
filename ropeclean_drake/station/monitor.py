"""Station health monitor: what a simulated station reports on ``station.status``."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import MakeVectorVariable, abs as sym_abs, if_then_else, logical_and, logical_not, logical_or
from pydrake.systems.primitives import SymbolicVectorSystem

from ..expressions import is_finite
from ..status import Status

FLAGS = (Status.LIMIT, Status.OVERLOAD, Status.NONFINITE)


def station_monitor(q_range, force_capacity: float, period: float) -> SymbolicVectorSystem:
    """Status flags from the measured nut positions (2) and forces (2), sampled every ``period``.

    LIMIT when a nut leaves its travel [q_min, q_max] (the workspace's nut range), OVERLOAD
    above the load-cell capacity, NONFINITE on a NaN or infinite value. Flags latch: once
    raised they stay until the simulation is reset, as a drive fault does. One discrete C++
    system: a state per flag (0 or 1); the output is the ``Status`` code.
    """
    flag, u, update, code = station_monitor_law(q_range, force_capacity)
    return SymbolicVectorSystem(state=flag, input=u, dynamics=np.array(update), output=code, time_period=period)


def station_monitor_law(q_range, force_capacity: float):
    """(state, input, dynamics, output) of ``station_monitor``."""
    lo, hi = (np.asarray(v, float).tolist() for v in q_range)
    flag = MakeVectorVariable(len(FLAGS), "flag")
    u = MakeVectorVariable(4, "u")      # [q (2), force (2)]
    q, f = u[:2], u[2:]
    finite = is_finite(*u)
    raised = {
        Status.LIMIT: logical_and(finite, logical_or(*[logical_or(v < a, v > b) for v, a, b in zip(q, lo, hi)])),
        Status.OVERLOAD: logical_and(finite, logical_or(*[sym_abs(v) > force_capacity for v in f])),
        Status.NONFINITE: logical_not(finite),
    }
    update = [if_then_else(logical_or(flag[i] > 0.5, raised[name]), 1.0, 0.0) for i, name in enumerate(FLAGS)]
    code = sum(float(name) * flag[i] for i, name in enumerate(FLAGS))
    return list(flag), list(u), update, [code]
