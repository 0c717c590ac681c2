"""Polynomials of many systems at once: rows of coefficients, highest power first, one row per
draw, so that a band of plants (the tuner's 200 draws, a certificate's 27 plants) is analysed in
a few array operations instead of one transfer-function object per plant.

A single polynomial is a 1-D array, as numpy's ``polymul`` takes it; many are an (N, k) array.
Functions broadcast a 1-D polynomial against rows."""

from __future__ import annotations

import numpy as np


def multiply(a, b) -> np.ndarray:
    """The product of ``a`` and ``b`` (rows or 1-D, broadcast): out[..., i + j] += a[..., i] b[..., j]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros(shape + (a.shape[-1] + b.shape[-1] - 1,))
    for i in range(a.shape[-1]):
        out[..., i:i + b.shape[-1]] += a[..., i:i + 1] * b
    return out


def add(a, b) -> np.ndarray:
    """The sum of ``a`` and ``b`` (rows or 1-D, broadcast), aligned at the constant term."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(a.shape[-1], b.shape[-1])

    def padded(p):
        return np.concatenate([np.zeros(p.shape[:-1] + (n - p.shape[-1],)), p], axis=-1)
    return padded(a) + padded(b)


def subtract(a, b) -> np.ndarray:
    """``a - b``, aligned as ``add``."""
    return add(a, -np.asarray(b, float))


def evaluate(p, s) -> np.ndarray:
    """p(s) by Horner's rule: ``p`` 1-D with ``s`` of any shape, or rows (N, k) with ``s`` (N, ...)."""
    p = np.asarray(p, float)
    s = np.asarray(s)
    extra = (1,) * max(s.ndim - (p.ndim - 1), 0)
    c = p.reshape(p.shape[:-1] + extra + (p.shape[-1],))
    y = np.zeros(np.broadcast_shapes(c.shape[:-1], s.shape), dtype=np.result_type(s, float))
    for k in range(p.shape[-1]):
        y = y * s + c[..., k]
    return y


def hurwitz(rows) -> np.ndarray:
    """Per row, the Routh-Hurwitz verdict of ``loops.routh_hurwitz`` (``stable``): no sign change
    in the Routh array's first column, no zero pivot or zero row (a root on the imaginary axis or
    symmetric about the origin: ``marginal``, not stable), and a nonzero constant term. Rows of
    one degree, leading coefficient nonzero; raises ``ValueError`` for a non-finite coefficient."""
    p = np.atleast_2d(np.asarray(rows, float))
    if not np.all(np.isfinite(p)):
        raise ValueError("polynomial has non-finite coefficients")
    if np.any(p[:, 0] == 0):
        raise ValueError("hurwitz: a row's leading coefficient is zero (trim it to its degree)")
    n = p.shape[1] - 1
    cols = (n + 2) // 2
    upper, lower = np.zeros((len(p), cols)), np.zeros((len(p), cols))
    upper[:, :len(p[0, 0::2])], lower[:, :len(p[0, 1::2])] = p[:, 0::2], p[:, 1::2]
    first = [upper[:, 0], lower[:, 0]] if n >= 1 else [upper[:, 0]]
    ok = p[:, -1] != 0
    for _ in range(2, n + 1):
        pivot = lower[:, 0]
        ok &= pivot != 0   # a zero pivot (a zero row has one): marginal
        safe = np.where(pivot != 0, pivot, 1.0)[:, None]
        nxt = np.zeros_like(lower)
        nxt[:, :-1] = (lower[:, :1] * upper[:, 1:] - upper[:, :1] * lower[:, 1:]) / safe
        upper, lower = lower, nxt
        first.append(lower[:, 0])
    column = np.stack(first, axis=1)
    signs = np.sign(column)
    return ok & np.all(signs == signs[:, :1], axis=1) & (signs[:, 0] != 0)
