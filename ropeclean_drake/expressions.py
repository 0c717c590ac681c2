"""Small helpers for the laws written as ``pydrake.symbolic`` expressions.

Every stage that runs at the control rate in a simulated loop is a ``SymbolicVectorSystem`` (or a
C++ primitive), so that Drake evaluates it in C++. These are the few operations those laws share.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.symbolic import abs as sym_abs, if_then_else, logical_and, max as sym_max, min as sym_min


def clamp(value, low, high):
    """min(max(value, low), high)."""
    return sym_min(sym_max(value, low), high)


def is_finite(*values):
    """The formula 'every value is finite' (a NaN fails every comparison)."""
    return logical_and(*[sym_abs(v) < math.inf for v in values])


def nan_unless(condition, value):
    """``value`` where ``condition`` holds, else NaN. (Drake's symbolic layer refuses a NaN
    constant; inf - inf makes one at evaluation.)"""
    return if_then_else(condition, value, math.inf) + if_then_else(condition, 0.0, -math.inf)


def symbolic_arithmetic():
    """A context for numpy arithmetic on arrays of expressions: Drake's symbolic layer can leave the
    FP "invalid" flag raised (seen in the hardware tests' processes: any float matrix dotted with a
    vector of Variables), which numpy then reports after an object-array dot or add as a
    RuntimeWarning. No number is computed while a law is built, so the flag means nothing there."""
    return np.errstate(invalid="ignore")
