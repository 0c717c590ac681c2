"""Laws compiled for the batched engine: ``expressions.straight_line``'s scalar code in one loop over
the draws, compiled by numba.

A step of the batched loop in numpy is some 600 array calls whose fixed cost dominates up to
hundreds of draws; compiled, a law costs one call a step. The code is Drake's order of evaluation
as ``expressions.vectorized`` writes it, in scalar form: the same operations on the same values,
with IEEE division (numba's ``error_model="numpy"``), no fused multiply-add, and C's ``pow`` with
the exponent read at run time (a constant exponent 2 would be turned into x * x, which differs
from pow in the last bit for about one value in a thousand).

A law's module is written once into the cache folder (``ROPECLEAN_CACHE``, default
``~/.cache/ropeclean_drake``) under the hash of its source, so that numba's own cache compiles it
once per machine, not once per process or worker.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..expressions import straight_line
from ..physics import kinematics

PREAMBLE = """# written by ropeclean_drake.montecarlo.compiled from a law's expressions; do not edit
import math

import numpy as np
from numba import njit

inf, nan = math.inf, math.nan
"""   # a compiled module's imports and names

_HEADER = PREAMBLE + """

@njit(cache=True, error_model="numpy", nogil=True)
def law(x, out, pw):
    for n in range(x.shape[1]):
"""

_LOADED = {}   # modules by their source's hash; and "ends_many"


def cache_folder() -> Path:
    """Where compiled laws are kept: ``ROPECLEAN_CACHE`` or ~/.cache/ropeclean_drake, then laws/."""
    root = os.environ.get("ROPECLEAN_CACHE") or Path.home() / ".cache" / "ropeclean_drake"
    return Path(root) / "laws"


_FLOAT = re.compile(r"(?<![\w.])(?:\d+\.\d*(?:e[+-]?\d+)?|\d+e[+-]?\d+)")   # a number as repr writes it
_ENTRY = re.compile(r"pw\[(\d+)\]")


def tabulated(code, exponents, constants: list) -> list:
    """``code`` (lines of ``expressions.straight_line``'s scalar dialect, whose ``pw[k]`` are
    ``exponents[k]``) with every number read from ``pw`` instead, its entries appended to
    ``constants``: the same value in the same operation, the same bits, and code that depends on a
    law's form only, not on its numbers (its gains), so that it compiles once per form."""
    start = len(constants)
    constants += list(exponents)
    out = []
    for line in code:
        line = _ENTRY.sub(lambda m: f"pw[{start + int(m.group(1))}]", line)

        def entry(match):
            constants.append(float(match.group()))
            return f"pw[{len(constants) - 1}]"
        out.append(_FLOAT.sub(entry, line))
    return out


class CompiledLaw:
    """The ``outputs`` (expressions) of the ``inputs`` (Variables) for many draws: called with an
    (inputs, N) array, one column per draw, it returns (outputs, N). Its numbers are read at run
    time (``tabulated``)."""

    def __init__(self, outputs, inputs):
        inputs = list(inputs)
        lines, results, exponents = straight_line(list(outputs), inputs, "scalar", indent=" " * 8)
        reads = [f"        v{k} = x[{k}, n]" for k in range(len(inputs))]
        constants = []
        code = tabulated(lines + [f"        out[{j}, n] = {r}" for j, r in enumerate(results)], exponents, constants)
        self.source = _HEADER + "\n".join(reads + code) + "\n"
        self.size = len(results)
        self._pw = np.array(constants + [0.0])
        self._law = load_compiled(self.source)

    def __call__(self, *blocks) -> np.ndarray:
        """The outputs for the inputs given as blocks of (size, N) arrays, in order."""
        x = np.ascontiguousarray(np.vstack(blocks), dtype=float)
        out = np.empty((self.size, x.shape[1]))
        self._law(x, out, self._pw)
        return out


def load_compiled(source: str, name: str = "law"):
    """The function ``name`` of the module ``source``, kept in the cache folder (written once,
    atomically) and loaded once per process."""
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    if digest in _LOADED:
        return getattr(_LOADED[digest], name)
    folder = cache_folder()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:   # a home without write access: a folder of this machine's temporary files
        folder = Path(tempfile.gettempdir()) / "ropeclean_drake_laws"
        folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"law_{digest}.py"
    if not path.exists():
        with tempfile.NamedTemporaryFile("w", dir=folder, suffix=".tmp", delete=False) as f:
            f.write(source)
        os.replace(f.name, path)
    spec = importlib.util.spec_from_file_location(f"ropeclean_law_{digest}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module   # numba's cache finds a compiled law's module by its name
    spec.loader.exec_module(module)
    _LOADED[digest] = module
    return getattr(module, name)


_KINEMATICS_DRIVER = """

@njit(cache=True, error_model="numpy", nogil=True)
def ends_many(b, l, d, q, tol, two, out, ok):
    for n in range(q.shape[1]):
        x2 = newton_x2(b, l, q[0, n], q[1, n], two)
        ok[n] = not math.isnan(x2)
        if ok[n]:
            x1, x2 = polish_pose(b, l, q[0, n], q[1, n], x2, tol, two)
            out[0, n] = x1 + d * math.sin(x2)
            out[1, n] = x1 - d * math.sin(x2)
"""


def ends_from_nuts_many(geom, q):
    """``kinematics.ends_from_nuts`` for the columns of ``q`` (2, N): (h (2, N), ok (N,)), compiled
    from the very source of ``kinematics.side2_residual``, ``newton_x2`` and ``polish_pose``; a
    column not ok (non-finite, or where Newton wanders and ``forward`` brackets) is left to
    ``kinematics.ends_from_nuts``."""
    if "ends_many" not in _LOADED:
        parts = [PREAMBLE]
        for fn in (kinematics.side2_residual, kinematics.newton_x2, kinematics.polish_pose):
            parts.append('@njit(cache=True, error_model="numpy", nogil=True)\n' + inspect.getsource(fn))
        _LOADED["ends_many"] = load_compiled("\n\n".join(parts) + _KINEMATICS_DRIVER, "ends_many")
    q = np.ascontiguousarray(q, dtype=float)
    out, ok = np.full((2, q.shape[1]), np.nan), np.zeros(q.shape[1], bool)
    _LOADED["ends_many"](geom.b, geom.l, geom.d, q, 1e-13, 2.0, out, ok)
    return out, ok & np.isfinite(q).all(axis=0)
