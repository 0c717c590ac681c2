"""What the batched engine compiles with numba besides the loop's wiring (``montecarlo.fused``): the
laws' numbers read at run time (``tabulated``), the safety supervisor's step compiled from the
rules' own source (``supervisor_source``), and the cache of compiled modules (``load_compiled``).

A law is ``expressions.straight_line``'s scalar code, Drake's order of evaluation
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

from .. import safety
from ..physics import kinematics

PREAMBLE = """# written by ropeclean_drake.montecarlo.compiled from a law's expressions; do not edit
import math

import numpy as np
from numba import njit

inf, nan = math.inf, math.nan
"""   # a compiled module's imports and names

_LOADED = {}   # modules by their source's hash; and "supervise_many"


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


_SUPERVISOR_STEP = """

@njit(cache=True, error_model="numpy", nogil=True)
def pad_ends(q1, q2, p):
    # kinematics.ends_from_nuts: (h1, h2, 0); 1 where it raises (nuts not finite); 2 where Newton
    # wanders and ``forward`` would bracket (undecided here)
    if not (math.isfinite(q1) and math.isfinite(q2)):
        return nan, nan, 1
    x2 = newton_x2(p[P_B], p[P_L], q1, q2, p[P_TWO])
    if math.isnan(x2):
        return nan, nan, 2
    x1, x2 = polish_pose(p[P_B], p[P_L], q1, q2, x2, p[P_TOL], p[P_TWO])
    return x1 + p[P_D] * math.sin(x2), x1 - p[P_D] * math.sin(x2), 0


@njit(cache=True, error_model="numpy", nogil=True)
def supervisor_step(x, command, position, force, ir, status, operator_on, p, out):
    # SafetySupervisor.Update: the next state into out; False where the pads' distances are undecided
    now = supervisor_causes(force, ir, status, operator_on, p)
    blocked = False
    if x[0] == RETRACT and not now:
        h1, h2, held = pad_ends(x[6], x[7], p)
        if held == 2:
            return False
        blocked = held == 1
        if not blocked:
            n1, n2, present = pad_ends(position[0], position[1], p)
            if present == 2:
                return False
            blocked = present == 1 or obstacle_on_way_back(ir, h1, h2, n1, n2, p)
    if supervisor_mode(x, now, blocked, p, out):
        out[4] = command[0]
        out[5] = command[1]
    limit_command(x, p, out)
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def supervise_many(x, command, position, force, ir, status, operator_on, p, out, decided):
    for n in range(x.shape[1]):
        step = np.empty(8)
        decided[n] = supervisor_step(x[:, n], command[:, n], position[:, n], force[:, n], ir[:, n], status[0, n],
                                     operator_on[0, n], p, step)
        out[:, n] = step
"""


def supervisor_source() -> str:
    """Compiled code of the safety supervisor's step, ``supervisor_step(x, command, position, force,
    ir, status, operator_on, p, out)``: the very source of ``safety``'s rules
    (``supervisor_causes``, ``supervisor_mode``, ``obstacle_on_way_back``, ``limit_command``) and of
    the forward kinematics (``side2_residual``, ``newton_x2``, ``polish_pose``), with their
    constants; p is ``safety.supervisor_parameters``. Where the forward kinematics needs Brent's
    bracket it returns False (undecided: the step is left to Python)."""
    constants = [f"{name} = {getattr(safety, name)!r}" for name in safety.RULE_CONSTANTS]
    constants += [f"{name} = {value!r}" for name, value in vars(safety).items() if re.fullmatch(r"P_[A-Z]+", name)]
    parts = ["\n".join(constants)]
    for fn in (kinematics.side2_residual, kinematics.newton_x2, kinematics.polish_pose, safety.supervisor_causes,
               safety.obstacle_on_way_back, safety.supervisor_mode, safety.limit_command):
        parts.append('@njit(cache=True, error_model="numpy", nogil=True)\n' + inspect.getsource(fn))
    return "\n\n".join(parts) + _SUPERVISOR_STEP


def supervise_many(x, command, position, force, ir, status, operator_on, p):
    """``supervisor_step`` of each column (the states x (8, N), the inputs (size, N)): (next states,
    decided (N,))."""
    if "supervise_many" not in _LOADED:
        _LOADED["supervise_many"] = load_compiled(PREAMBLE + "\n\n" + supervisor_source(), "supervise_many")
    args = [np.ascontiguousarray(v, dtype=float) for v in (x, command, position, force, ir, status, operator_on)]
    out, decided = np.empty_like(args[0]), np.zeros(x.shape[1], bool)
    _LOADED["supervise_many"](*args, np.asarray(p, float), out, decided)
    return out, decided
