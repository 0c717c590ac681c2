"""Small helpers for the laws written as ``pydrake.symbolic`` expressions.

Every stage that runs at the control rate in a simulated loop is a ``SymbolicVectorSystem`` (or a
C++ primitive), so that Drake evaluates it in C++. These are the few operations those laws share.
"""

from __future__ import annotations

import math
import operator

import numpy as np
from pydrake import symbolic
from pydrake.symbolic import (
    Expression,
    ExpressionKind,
    Formula,
    FormulaKind,
    Variable,
    abs as sym_abs,
    if_then_else,
    logical_and,
    max as sym_max,
    min as sym_min,
)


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


def _fold(op):
    return lambda parts: "(" + f" {op} ".join(parts) + ")"


def _call(name):
    return lambda parts: f"{name}({', '.join(parts)})"


# pydrake.symbolic's constructors (``Unapply``'s first item), as numpy code on their arguments' names
_NUMPY_CODE = {
    symbolic._reduce_add: _fold("+"), symbolic._reduce_mul: _fold("*"),
    operator.truediv: _fold("/"), operator.lt: _fold("<"), operator.le: _fold("<="), operator.gt: _fold(">"),
    operator.ge: _fold(">="), operator.eq: _fold("=="), operator.ne: _fold("!="),
    symbolic.logical_and: lambda p: "np.logical_and.reduce([" + ", ".join(p) + "])",
    symbolic.logical_or: lambda p: "np.logical_or.reduce([" + ", ".join(p) + "])",
    symbolic.logical_not: _call("np.logical_not"),
    symbolic.if_then_else: _call("np.where"), symbolic.min: _call("np.minimum"), symbolic.max: _call("np.maximum"),
    symbolic.abs: _call("np.abs"), symbolic.pow: _call("np.power"), symbolic.sqrt: _call("np.sqrt"),
    symbolic.sin: _call("np.sin"), symbolic.cos: _call("np.cos"), symbolic.tan: _call("np.tan"),
    symbolic.asin: _call("np.arcsin"), symbolic.acos: _call("np.arccos"), symbolic.atan: _call("np.arctan"),
    symbolic.atan2: _call("np.arctan2"), symbolic.exp: _call("np.exp"), symbolic.log: _call("np.log"),
    symbolic.tanh: _call("np.tanh"), symbolic.isnan: _call("np.isnan"),
}


def vectorized(outputs, inputs):
    """A numpy function of the ``inputs`` (Variables) giving the ``outputs`` (expressions), each
    input an array (one entry per draw): the same law, evaluated for many draws at once.

    The expression trees are walked once (``Expression.Unapply``) into straight-line numpy code,
    every shared subtree computed once; sums and products keep Drake's order of terms, so that a
    draw's value is Drake's to rounding. Returns ``f(*arrays) -> list of arrays``."""
    inputs = list(inputs)
    names = {v.get_id(): f"v{k}" for k, v in enumerate(inputs)}
    lines, memo = [], {}

    def emit(e):
        if isinstance(e, (int, float)):
            return repr(float(e))
        if isinstance(e, Variable):
            return names[e.get_id()]
        if isinstance(e, Expression) and e.get_kind() == ExpressionKind.Var:
            return names[next(iter(e.GetVariables())).get_id()]
        if isinstance(e, Expression) and e.get_kind() == ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        key = e.to_string()
        if key in memo:
            return memo[key]
        if isinstance(e, Formula) and e.get_kind() in (FormulaKind.True_, FormulaKind.False_):
            return repr(e.get_kind() == FormulaKind.True_)
        function, args = e.Unapply()
        if function not in _NUMPY_CODE:
            raise ValueError(f"vectorized: no numpy form for {getattr(function, '__name__', function)} in {key[:80]}")
        code = _NUMPY_CODE[function]([emit(a) for a in args])
        name = f"t{len(lines)}"
        lines.append(f"    {name} = {code}")
        memo[key] = name
        return name

    results = [emit(o) for o in outputs]
    source = (f"def law({', '.join(names.values())}):\n" + "\n".join(lines)
              + f"\n    return [{', '.join(results)}]\n")
    scope = {"np": np, "inf": math.inf, "nan": math.nan}
    exec(compile(source, "<vectorized law>", "exec"), scope)   # noqa: S102 - code written above, from the law
    return scope["law"]
