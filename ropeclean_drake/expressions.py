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


def _std_min(parts):
    """std::min(a, b), as Drake evaluates min: b if b < a else a (with a NaN, not numpy's)."""
    a, b = parts
    return f"np.where({b} < {a}, {b}, {a})"


def _std_max(parts):
    """std::max(a, b): b if a < b else a."""
    a, b = parts
    return f"np.where({a} < {b}, {b}, {a})"


# pydrake.symbolic's constructors (``Unapply``'s first item), as numpy code on their arguments' names
_NUMPY_CODE = {
    symbolic._reduce_add: _sum, symbolic._reduce_mul: _product,
    operator.truediv: _fold("/"), operator.lt: _fold("<"), operator.le: _fold("<="), operator.gt: _fold(">"),
    operator.ge: _fold(">="), operator.eq: _fold("=="), operator.ne: _fold("!="),
    symbolic.logical_and: _fold("&"), symbolic.logical_or: _fold("|"), symbolic.logical_not: _call("np.logical_not"),
    symbolic.if_then_else: _call("np.where"), symbolic.min: _std_min, symbolic.max: _std_max,
    symbolic.abs: _call("np.abs"), symbolic.pow: _call("_pow"), symbolic.sqrt: _call("np.sqrt"),
    symbolic.sin: _call("np.sin"), symbolic.cos: _call("np.cos"), symbolic.tan: _call("np.tan"),
    symbolic.asin: _call("np.arcsin"), symbolic.acos: _call("np.arccos"), symbolic.atan: _call("np.arctan"),
    symbolic.atan2: _call("np.arctan2"), symbolic.exp: _call("np.exp"), symbolic.log: _call("np.log"),
    symbolic.tanh: _call("np.tanh"), symbolic.isnan: _call("np.isnan"), symbolic.floor: _call("np.floor"),
    symbolic.ceil: _call("np.ceil"),
}

# the same, as scalar Python code for a compiled loop over the draws (``compiled``); a power's
# exponent is read from an argument, so that the compiler cannot turn pow(x, 2) into x * x
_SCALAR_CODE = {
    **_NUMPY_CODE,
    symbolic.logical_and: lambda p: "(" + " and ".join(p) + ")", symbolic.logical_or: lambda p: "(" + " or ".join(p) + ")",
    symbolic.logical_not: lambda p: f"(not {p[0]})", symbolic.if_then_else: lambda p: f"({p[1]} if {p[0]} else {p[2]})",
    symbolic.min: lambda p: f"({p[1]} if {p[1]} < {p[0]} else {p[0]})",
    symbolic.max: lambda p: f"({p[1]} if {p[0]} < {p[1]} else {p[0]})",
    symbolic.abs: _call("abs"), symbolic.pow: _call("math.pow"), symbolic.sqrt: _call("math.sqrt"),
    symbolic.sin: _call("math.sin"), symbolic.cos: _call("math.cos"), symbolic.tan: _call("math.tan"),
    symbolic.asin: _call("math.asin"), symbolic.acos: _call("math.acos"), symbolic.atan: _call("math.atan"),
    symbolic.atan2: _call("math.atan2"), symbolic.exp: _call("math.exp"), symbolic.log: _call("math.log"),
    symbolic.tanh: _call("math.tanh"), symbolic.isnan: _call("math.isnan"),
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


def straight_line(outputs, inputs, dialect: str = "numpy", indent: str = "    "):
    """(lines, results, constants) of the ``outputs`` (expressions) as straight-line code on the
    ``inputs`` (Variables) named v0, v1, ...: the expression trees walked once
    (``Expression.Unapply``), every shared subtree computed once, in Drake's order of evaluation
    (a sum: its constant, then each term times its coefficient; a product: its constant times each
    factor in turn; a power: C's pow), so that a value is Drake's to the bit. ``dialect``: numpy
    (arrays, one entry per draw) or scalar (``_SCALAR_CODE``; a power's exponent, when a number, is
    ``pw[k]`` with ``constants[k]``)."""
    table = _NUMPY_CODE if dialect == "numpy" else _SCALAR_CODE
    names = {v.get_id(): f"v{k}" for k, v in enumerate(inputs)}
    lines, memo, constants = [], {}, []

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
        if function not in table:
            raise ValueError(f"vectorized: no numpy form for {getattr(function, '__name__', function)} in {key[:80]}")
        parts = [emit(a) for a in args]
        if function is symbolic.pow and dialect == "scalar" and not parts[1].isidentifier():
            constants.append(float(parts[1]))
            parts[1] = f"pw[{len(constants) - 1}]"
        code = table[function](parts)
        if code.startswith("-") and code[1:].isidentifier():   # a negation: written where it is used
            memo[key] = code
            return code
        name = f"t{len(lines)}"
        lines.append(f"{indent}{name} = {code}")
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
    return lines, results, constants


def vectorized(outputs, inputs):
    """A numpy function of the ``inputs`` (Variables) giving the ``outputs`` (expressions), each
    input an array (one entry per draw): the same law, evaluated for many draws at once
    (``straight_line``). Returns ``f(*arrays) -> list of arrays``."""
    inputs = list(inputs)
    lines, results, _ = straight_line(outputs, inputs)
    source = (f"def law({', '.join(f'v{k}' for k in range(len(inputs)))}):\n" + "\n".join(lines)
              + f"\n    return [{', '.join(results)}]\n")
    scope = {"np": np, "inf": math.inf, "nan": math.nan, "_pow": _pow}
    exec(compile(source, "<vectorized law>", "exec"), scope)   # noqa: S102 - code written above, from the law
    scope["law"].source = source
    return scope["law"]
