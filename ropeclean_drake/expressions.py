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


def _sum(parts):
    """Drake evaluates a sum as its constant plus each term in turn: a constant 0 adds nothing (but
    a zero's sign), and adding a term -1 * t is subtracting t, to the bit."""
    if len(parts) > 1 and parts[0] in ("0.0", "-0.0"):
        parts = parts[1:]
    code = parts[0]
    for part in parts[1:]:
        code += f" - {part[1:]}" if part.startswith("-") and part[1:].isidentifier() else f" + {part}"
    return f"({code})"


def _product(parts):
    """Drake evaluates a product as its constant times each factor in turn: a constant 1 multiplies
    by nothing, and -1 is a negation, to the bit."""
    if len(parts) > 1 and parts[0] == "1.0":
        parts = parts[1:]
    elif len(parts) == 2 and parts[0] == "-1.0":
        return f"-{parts[1]}"
    elif len(parts) > 2 and parts[0] == "-1.0":
        parts = [f"(-{parts[1]})"] + parts[2:]
    return "(" + " * ".join(parts) + ")"


# pydrake.symbolic's constructors (``Unapply``'s first item), as numpy code on their arguments' names
_NUMPY_CODE = {
    symbolic._reduce_add: _sum, symbolic._reduce_mul: _product,
    operator.truediv: _fold("/"), operator.lt: _fold("<"), operator.le: _fold("<="), operator.gt: _fold(">"),
    operator.ge: _fold(">="), operator.eq: _fold("=="), operator.ne: _fold("!="),
    symbolic.logical_and: _fold("&"), symbolic.logical_or: _fold("|"), symbolic.logical_not: _call("np.logical_not"),
    symbolic.if_then_else: _call("np.where"), symbolic.min: _call("np.minimum"), symbolic.max: _call("np.maximum"),
    symbolic.abs: _call("np.abs"), symbolic.pow: _call("_pow"), symbolic.sqrt: _call("np.sqrt"),
    symbolic.sin: _call("np.sin"), symbolic.cos: _call("np.cos"), symbolic.tan: _call("np.tan"),
    symbolic.asin: _call("np.arcsin"), symbolic.acos: _call("np.arccos"), symbolic.atan: _call("np.arctan"),
    symbolic.atan2: _call("np.arctan2"), symbolic.exp: _call("np.exp"), symbolic.log: _call("np.log"),
    symbolic.tanh: _call("np.tanh"), symbolic.isnan: _call("np.isnan"), symbolic.floor: _call("np.floor"),
    symbolic.ceil: _call("np.ceil"),
}


def _pow(base, exponent):
    """C's pow elementwise, as Drake evaluates a power: numpy squares for an exponent 2 given as a
    number, which differs from pow in the last bit for about one base in a thousand."""
    if np.ndim(exponent) == 0 and np.ndim(base) > 0:
        return np.power(base, np.full(np.shape(base), exponent))   # a full array: no squaring
    if np.ndim(exponent) == 0 and np.ndim(base) == 0:
        return math.pow(base, exponent)
    base, exponent = np.broadcast_arrays(np.asarray(base, float), np.asarray(exponent, float))
    return np.power(base, np.array(exponent))


class _Code(str):
    """Code already written (a sum's term), passed through ``emit`` as it is."""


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
        if isinstance(e, _Code):
            return str(e)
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
        if function is symbolic._reduce_add:   # Drake: constant, then + term * coefficient, term by term
            args = [args[0]] + [_add_term(a) for a in args[1:]]
        if function not in _NUMPY_CODE:
            raise ValueError(f"vectorized: no numpy form for {getattr(function, '__name__', function)} in {key[:80]}")
        code = _NUMPY_CODE[function]([emit(a) for a in args])
        if code.startswith("-") and code[1:].isidentifier():   # a negation: written where it is used
            memo[key] = code
            return code
        name = f"t{len(lines)}"
        lines.append(f"    {name} = {code}")
        memo[key] = name
        return name

    def _add_term(a):
        """A sum's term c * t as Drake evaluates it inside the sum, t first and then times c (a
        product standing alone is c times its factors in turn: another rounding)."""
        if not (isinstance(a, Expression) and a.get_kind() == ExpressionKind.Mul):
            return a
        _, (c, *factors) = a.Unapply()
        c = float(c) if isinstance(c, (int, float)) else float(c.Evaluate())
        product = emit(factors[0]) if len(factors) == 1 else "(" + " * ".join(emit(f) for f in factors) + ")"
        if c == 1.0:
            return _Code(product)
        if c == -1.0:
            return _Code(f"-{product}" if product.isidentifier() else f"(-{product})")
        return _Code(f"({product} * {c!r})")

    results = [emit(o) for o in outputs]
    source = (f"def law({', '.join(names.values())}):\n" + "\n".join(lines)
              + f"\n    return [{', '.join(results)}]\n")
    scope = {"np": np, "inf": math.inf, "nan": math.nan, "_pow": _pow}
    exec(compile(source, "<vectorized law>", "exec"), scope)   # noqa: S102 - code written above, from the law
    scope["law"].source = source
    return scope["law"]
