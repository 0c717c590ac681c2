"""The batched engine's whole loop as one compiled function: every draw run to its own end, step
after step, inside a single numba call.

A step of Drake's loop from Python costs tens of microseconds whatever it computes; here the same
step, stage by stage, is written once as compiled code: the laws' own scalar code
(``expressions.straight_line``, one function per law, its numbers read at run time:
``compiled.tabulated``), the affine stages' products summed as Eigen sums them (``_Product``), the
safety supervisor's rules compiled from their own source (``compiled.supervisor_source``), and the
wiring and the order of evaluation of Drake's ``Simulator`` (outputs from x_k, then every update
due at t_k). A draw's values are therefore Drake's to the bit (``tests/test_batched_loop.py``).
Each draw has its own number of steps (its scenario's duration).

The module of a loop is written into the compiled laws' cache folder under the hash of its source
(``compiled.load_compiled``), so that numba compiles it once per machine.
"""

from __future__ import annotations

import hashlib

import numpy as np

from ..expressions import straight_line
from .compiled import PREAMBLE, load_compiled, supervisor_source, tabulated

_JIT = '@njit(cache=True, error_model="numpy", nogil=True)\n'


class _Product:
    """A ``batched.Product``'s entries nonzero in any draw, each row's in column order, and their
    values (draws or 1, entries): unrolled into code by ``plus``. Eigen sums a dense product's zeros
    too, but while the states are finite adding 0 x changes no bit (a sum from +0.0 is never
    -0.0), as ``batched.Product`` relies on for a shared matrix."""

    def __init__(self, product):
        self.zero, self.per_draw = product.zero, not product.shared and not product.zero
        if product.zero:
            self.rows, self.cols, self.values = [[] for _ in range(product.rows)], [], np.zeros((1, 0))
            return
        if product.shared:
            starts = product.row_start
            self.cols = product.cols.tolist()
            self.values = product.values[None, :].copy()
        else:
            r, c = np.nonzero((product.M != 0).any(axis=0))   # row-major: each row's entries in column order
            starts = np.searchsorted(r, np.arange(product.rows + 1))
            self.cols = c.tolist()
            self.values = np.ascontiguousarray(product.M[:, r, c])
        self.rows = [list(range(starts[i], starts[i + 1])) for i in range(product.rows)]

    def form(self) -> tuple:
        """What the code depends on: the entries' places and whether their values are per draw."""
        return (self.zero, self.per_draw, tuple(map(tuple, self.rows)), tuple(self.cols))

    def plus(self, start, values, v, i) -> str:
        """Row i of start + M v as ``batched.Product.plus`` sums it: start, or start + (0.0 + m v + ...)."""
        if self.zero:
            return start
        m = "n" if self.per_draw else "0"
        terms = "".join(f" + {values}[{m}, {k}] * {v}[{self.cols[k]}]" for k in self.rows[i])
        return f"{start} + (0.0{terms})"


class _AffineCode:
    """A ``batched.Affine`` as straight-line code: x' = (f0 + A x) + B u and y = (y0 + C x) + D u,
    its arrays the arguments ``{name}_f0``, ``{name}_A``, ... of the loop."""

    def __init__(self, name, affine):
        self.name = name
        self.products = {k: _Product(getattr(affine, k)) for k in "ABCD"}
        self.starts = {"f0": np.ascontiguousarray(affine.f0.T), "y0": np.ascontiguousarray(affine.y0.T)}

    def form(self) -> tuple:
        return tuple(p.form() for p in self.products.values()) + tuple(v.shape[0] > 1 for v in self.starts.values())

    def arguments(self) -> list:
        return [f"{self.name}_{k}" for k in ("f0", "A", "B", "y0", "C", "D")]

    def arrays(self) -> list:
        values = {k: p.values for k, p in self.products.items()}
        return [self.starts["f0"], values["A"], values["B"], self.starts["y0"], values["C"], values["D"]]

    def lines(self, which: str, x: str, u: str, out: str) -> list:
        """Code of the ``step`` (x' into ``out``) or the ``output`` (y into ``out``) at x, u."""
        start, first, second = ("f0", "A", "B") if which == "step" else ("y0", "C", "D")
        rows = self.starts[start].shape[1]
        s = "n" if self.starts[start].shape[0] > 1 else "0"
        name = self.name
        lines = []
        for i in range(rows):
            part = self.products[first].plus(f"{name}_{start}[{s}, {i}]", f"{name}_{first}", x, i)
            lines.append(f"{out}[{i}] = {self.products[second].plus(f'({part})', f'{name}_{second}', u, i)}")
        return lines


def _copy(target, source, size) -> list:
    """Lines copying ``size`` elements: ``target`` and ``source`` are templates of an element's
    index ("x[{}]", "y[{} + 4]", or a constant with no "{}"), unrolled (a slice costs a view a step)."""
    return [f"{target.format(i)} = {source.format(i)}" for i in range(size)]


class _Laws:
    """The scalar functions of the loop's laws, each ``law_<name>(x, out, pw)`` over its inputs' vector,
    with every number (gains, geometry, a power's exponent) read from one ``pw``
    (``compiled.tabulated``): one compiled module serves every controller of the same form."""

    def __init__(self):
        self.source, self.constants, self.sizes = [], [], {}

    def add(self, name, outputs, inputs):
        inputs = list(inputs)
        lines, results, exponents = straight_line(list(outputs), inputs, "scalar", indent="    ")
        code = tabulated(lines + [f"    out[{j}] = {r}" for j, r in enumerate(results)], exponents, self.constants)
        body = [f"    v{k} = x[{k}]" for k in range(len(inputs))] + code
        self.source.append(_JIT + f"def law_{name}(x, out, pw):\n" + "\n".join(body) + "\n")
        self.sizes[name] = (len(inputs), len(results))

    def call(self, name, pieces, out) -> list:
        """Lines that fill ``name``'s input buffer from ``pieces`` [(element template, size)] and
        call it into ``out``."""
        lines, offset = [], 0
        for source, size in pieces:
            lines += _copy(f"x_{name}[{{}} + {offset}]", source, size)
            offset += size
        if offset != self.sizes[name][0]:
            raise ValueError(f"fused loop: {name} takes {self.sizes[name][0]} inputs, wired {offset}")
        return lines + [f"law_{name}(x_{name}, {out}, pw)"]

    def buffers(self) -> list:
        return [f"x_{name} = np.empty({n_in})" for name, (n_in, _) in self.sizes.items()]


def _standalone(name, arguments, lines, args, rows, functions="") -> object:
    """``lines`` (one draw's code over x, u and out, after the ``functions``' source) compiled as a
    loop over the rows of (x (N, n), u (N, m)) into (N, rows): a piece of the fused loop alone, for
    its tests."""
    body = ["for n in range(x_all.shape[0]):", "    x = x_all[n]", "    u = u_all[n]", "    out = out_all[n]"]
    source = (PREAMBLE + "\n\n" + functions + "\n\n" + _JIT + f"def {name}(x_all, u_all, out_all{arguments}):\n"
              + "\n".join("    " + s for s in body + ["    " + line for line in lines]) + "\n")
    function = load_compiled(source, name)

    def run(x, u=None):
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty((len(x), rows))
        function(x, np.ascontiguousarray(x if u is None else u, dtype=float), out, *args)
        return out
    return run


def compiled_stage(affine) -> tuple:
    """(step, output) of a ``batched.Affine`` as the fused loop computes them, each
    f(x (N, n), u (N, m)) -> (N, rows)."""
    code = _AffineCode("stage", affine)
    arguments = "".join(", " + a for a in code.arguments())
    return tuple(_standalone(which, arguments, code.lines(which, "x", "u", "out"), code.arrays(),
                             code.starts[start].shape[1]) for which, start in (("step", "f0"), ("output", "y0")))


def compiled_law(outputs, inputs):
    """A law as the fused loop compiles it (``law_<name>(x, out, pw)``): f(values (N, inputs)) ->
    (N, outputs)."""
    laws = _Laws()
    laws.add("alone", outputs, inputs)
    return _standalone("law_many", ", pw", ["law_alone(x, out, pw)"], (np.array(laws.constants + [0.0]),),
                       laws.sizes["alone"][1], laws.source[0])


def _affines(loop) -> list:
    """The loop's affine stages as code (the plant, and the DOB's estimator in its modes), made
    once per ``BatchedLoop`` (its ``stage_code``): its key, its code and its arrays read them."""
    if loop.stage_code is None:
        loop.stage_code = [_AffineCode("plant", loop.plant)] + ([_AffineCode("dob", loop.dob)] if loop.with_dob else [])
    return loop.stage_code


_FUSED = {}   # FusedLoops by their laws and the form of their stages


def fused_loop(loop) -> "FusedLoop":
    """The ``FusedLoop`` of a ``BatchedLoop`` (unsupervised): its code written once per process for
    each set of laws (read as text: a changed law is another loop) and form of its stages, compiled
    once per machine."""
    laws = "|".join(f"{name}:{list(map(str, outputs))}:{list(map(str, inputs))}"
                    for name, (outputs, inputs) in loop.laws().items())
    key = hashlib.sha256((laws + repr([a.form() for a in _affines(loop)])).encode()).hexdigest()
    if key not in _FUSED:
        if len(_FUSED) >= 64:
            _FUSED.clear()
        _FUSED[key] = FusedLoop(loop)
    return _FUSED[key]


class FusedLoop:
    """The closed loop of a ``BatchedLoop``'s draws as one compiled function, with the safety
    supervisor when the loop has one (its rules compiled from their source,
    ``compiled.supervisor_source``): built from the loop's laws and the form of its stages, run on
    the draws of any ``BatchedLoop`` of the same controller (``fused_loop``)."""

    def __init__(self, loop):
        laws = _Laws()
        for name, law in loop.laws().items():
            laws.add(name, *law)
        self.pw = np.array(laws.constants + [0.0])
        self.supervised = loop.supervisor is not None
        rules = supervisor_source() + "\n\n" if self.supervised else ""
        self.source = PREAMBLE + "\n\n" + rules + "\n\n".join(laws.source) + "\n\n" + self._kernel(loop, laws)
        self._loop, self._first = load_compiled(self.source, "loop"), load_compiled(self.source, "first_outputs")

    @staticmethod
    def _kernel(loop, laws) -> str:
        rows = loop.rows
        n_law, nx, ny = loop.n_law, loop.nx, loop.ny
        nu = 6 + loop.n_brush
        dob = loop.with_dob
        supervised = loop.supervisor is not None
        affines = _affines(loop)
        plant = affines[0]
        buffers = [
            "x = x0[n].copy()", f"x_next = np.empty({nx})", f"y = np.empty({ny})", f"u = np.empty({nu})",
            "phi = np.zeros(1)", "phi_next = np.empty(1)",
            f"b = np.empty({loop.n_brush})", f"law = np.zeros({laws.sizes['control'][1]})", "pos = np.zeros(9)",
            f"c = np.empty({laws.sizes['control'][1]})", "pos_next = np.empty(9)",
            f"pose_rows = np.empty({laws.sizes['pose'][1]})", f"target = np.empty({laws.sizes['target'][1]})",
            "measured = np.empty(2)", "quantized = np.empty(2)",
        ] + laws.buffers()
        if dob:
            buffers += [f"x_dob = np.zeros({loop.n_dob})", f"x_dob_next = np.empty({loop.n_dob})",
                        "u_dob = np.empty(4)", "d_hat = np.empty(2)"]
        if supervised:   # SafetySupervisor's default state, the IR sensors' and the monitor's
            buffers += ["sup = np.zeros(8)", "sup[4] = sup[6] = q_start[n, 0]", "sup[5] = sup[7] = q_start[n, 1]",
                        "sup_next = np.empty(8)", "command = np.empty(2)", "nuts = np.empty(2)",
                        "x_ir = np.zeros(4)", "x_ir_next = np.empty(4)", "ir = np.empty(4)",
                        "flags = np.zeros(3)", "flags_next = np.empty(3)", "status = np.empty(1)"]
        # the station's outputs at t_k, from x_k (the command input is the supervisor's default state)
        nb, m, t = loop.n_brush, rows["force_measured"].start, rows["true_force"].start
        brush_in = [("phi[0]", 1), ("omega[n]", 1), ("brush[n, {}]", 6)]
        outputs = laws.call("brush_output", brush_in, "b")
        outputs += (_copy("u[{}]", "q_start[n, {}]", 2) + _copy("u[{} + 2]", "wall[n, k, {}]", 2)
                    + _copy("u[{} + 4]", "b[{}]", nb) + _copy(f"u[{{}} + {4 + nb}]", "noise[n, k, {}]", 2)
                    + plant.lines("output", "x", "u", "y") + _copy("measured[{}]", f"y[{{}} + {m}]", 2))
        if loop.quantizer is not None:
            outputs += laws.call("quantizer", [("measured[{}]", 2)], "quantized") + _copy("measured[{}]", "quantized[{}]", 2)
        q = rows["nut_position"].start
        hold = "sup[0]" if supervised else "0.0"
        step = []
        if supervised:   # the slower stages' outputs, from their states
            step += laws.call("ir_output", [("x_ir[{}]", 4), ("0.0", 8), ("d0[n, {}]", 4)], "ir")
            step += laws.call("monitor_output", [("flags[{}]", 3), ("0.0", 4)], "status")
        # the controller's outputs and next states from the same values
        step += laws.call("control", [("reference[n, {}]", 2), ("measured[{}]", 2), (hold, 1), ("op_force[n, {}]", 4),
                                      ("pos[{} + 6]", 2), ("law[{}]", n_law)], "c")
        dh = (f"c[{{}} + {n_law}]", 2)
        if dob:
            step += _copy("u_dob[{}]", "law[{} + 2]", 2) + _copy("u_dob[{} + 2]", "pos[{} + 4]", 2)
            step += affines[1].lines("output", "x_dob", "u_dob", "d_hat")
            step += ["for i in range(2):",
                     "    if d_hat[i] < -bound:", "        d_hat[i] = -bound",
                     "    elif d_hat[i] > bound:", "        d_hat[i] = bound"]
            step += laws.call("pose", [dh, ("d_hat[{}]", 2), ("op_pose[n, {}]", 4)], "pose_rows")
        else:
            step += laws.call("pose", [dh, ("op_pose[n, {}]", 4)], "pose_rows")
        step += laws.call("target", [("pose_rows[{}]", laws.sizes["pose"][1])], "target")
        step += laws.call("position", [("target[{}]", laws.sizes["target"][1]), (f"y[{{}} + {q}]", 2), (hold, 1),
                                        ("law[8]", 1), ("q0[n, {}]", 2), ("op_pose[n, {}]", 4), ("pos[{}]", 9)],
                          "pos_next")
        if supervised:   # the command goes to the supervisor, the supervisor's to the station
            step += ["command[0] = q0[n, 0] + pos[0]", "command[1] = q0[n, 1] + pos[1]",
                     "mode_out[n, k] = sup[0]", "reason_out[n, k] = sup[1]", "u[0] = sup[4]", "u[1] = sup[5]"]
        else:
            step += ["u[0] = q0[n, 0] + pos[0]", "u[1] = q0[n, 1] + pos[1]"]
        step += (_copy("force_out[n, k, {}]", f"y[{{}} + {t}]", 2) + _copy("measured_out[n, k, {}]", "measured[{}]", 2)
                 + ["if k == steps[n]:", "    break"]
                 # every update due at t_k, from the values above
                 + plant.lines("step", "x", "u", "x_next") + ["x, x_next = x_next, x"])
        step += laws.call("brush_update", brush_in, "phi_next") + ["phi[0] = phi_next[0]"]
        if supervised:
            pose_wall = rows["pose_and_wall"].start
            ir_update = laws.call("ir_update", [("x_ir[{}]", 4), (f"y[{{}} + {pose_wall}]", 4),
                                                ("noise_ir[n, k // ir_every, {}]", 4), ("d0[n, {}]", 4)], "x_ir_next")
            monitor_update = laws.call("monitor_update", [("flags[{}]", 3), (f"y[{{}} + {q}]", 2), ("measured[{}]", 2)],
                                       "flags_next")
            step += (["if k % ir_every == 0:"] + ["    " + s for s in ir_update + ["x_ir, x_ir_next = x_ir_next, x_ir"]]
                     + ["if k % monitor_every == 0:"]
                     + ["    " + s for s in monitor_update + ["flags, flags_next = flags_next, flags"]]
                     + _copy("nuts[{}]", f"y[{{}} + {q}]", 2)
                     + ["if not supervisor_step(sup, command, nuts, measured, ir, status[0], 1.0, sp, sup_next):",
                        "    undecided[n] = True", "    break",
                        "sup, sup_next = sup_next, sup"])
        if dob:
            step += affines[1].lines("step", "x_dob", "u_dob", "x_dob_next") + ["x_dob, x_dob_next = x_dob_next, x_dob"]
        step += ["law, c = c, law", "pos, pos_next = pos_next, pos"]   # c's leading n_law rows: the law's next state

        def function(name, args, lines):
            return _JIT + f"def {name}({args}):\n" + "\n".join("    " + s for s in lines) + "\n"
        station = "q_start, x0, wall, noise, omega, brush, " + ", ".join(plant.arguments()) + ", "
        first = function("first_outputs", station + "pw, q_out, measured_out", [
            "for n in range(x0.shape[0]):"] + ["    " + s for s in buffers] + ["    k = 0"]
            + ["    " + s for s in outputs]
            + ["    " + s for s in _copy("q_out[n, {}]", f"y[{{}} + {q}]", 2) + _copy("measured_out[n, {}]", "measured[{}]", 2)])
        dob_args = ", ".join(affines[1].arguments()) + ", " if dob else ""
        sup_args = "ir_every, monitor_every, noise_ir, d0, sp, mode_out, reason_out, undecided, " if supervised else ""
        run = function("loop", "steps, " + station + dob_args + "reference, op_force, q0, op_pose, bound, pw, "
                       + sup_args + "force_out, measured_out", [
            "for n in range(steps.size):"] + ["    " + s for s in buffers]
            + ["    for k in range(steps[n] + 1):"] + ["        " + s for s in outputs + step])
        return first + "\n\n" + run

    @staticmethod
    def _station(loop) -> tuple:
        c = np.ascontiguousarray
        return (c(loop.q_start), c(loop.x_plant), c(loop.wall), c(loop.noise_lc),
                c(loop.omega[:, 0]), c(loop.brush), *_affines(loop)[0].arrays())

    def first_outputs(self, loop):
        """(nut positions (N, 2), measured force (N, 2)) of ``loop``'s draws at t = 0, as the loop
        computes them."""
        N = len(loop.runs)
        q, measured = np.empty((N, 2)), np.empty((N, 2))
        self._first(*self._station(loop), self.pw, q, measured)
        return q, measured

    def run(self, loop, op_force, q0, op_pose) -> dict:
        """{force, measured (N, K + 1, 2); with the supervisor, its mode and reason (N, K + 1) and
        the draws left undecided (N,)} of ``loop``'s draws from the operating point (op_force (N, 4),
        q0 (N, 2), op_pose (N, 4)), K the most steps; a draw's rows past its own end (or past the
        step where its supervisor was undecided: ``compiled.supervisor_source``) are NaN."""
        N, K = len(loop.runs), loop.steps
        out = {"force": np.full((N, K + 1, 2), np.nan), "measured": np.full((N, K + 1, 2), np.nan)}
        dob = _affines(loop)[1].arrays() if loop.with_dob else []
        c = np.ascontiguousarray
        supervisor = []
        if self.supervised:
            out.update(mode=np.zeros((N, K + 1)), reason=np.zeros((N, K + 1)), undecided=np.zeros(N, bool))
            supervisor = [loop.ir_every, loop.monitor_every, c(loop.noise_ir), c(loop.d0),
                          np.asarray(loop.supervisor, float), out["mode"], out["reason"], out["undecided"]]
        self._loop(loop.draw_steps.astype(np.int64), *self._station(loop), *dob, c(loop.reference), c(op_force),
                   c(q0), c(op_pose), float(loop.controller.dob.max_estimate), self.pw, *supervisor,
                   out["force"], out["measured"])
        return out
