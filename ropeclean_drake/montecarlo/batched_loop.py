"""The batched engine: many draws of the supervised linear station's closed loop in one array loop.

Each draw is a ``RunConfig`` (``scenarios.run_config``) as the Drake engine runs it: the same
scenario, mode, controller and periods for every draw of a batch; its own plant in the band,
contact, servo scales, initial pose, brush, wall, noise seed and load-cell noise. Nothing here is a
second copy of a law: the stages are the very matrices and expressions the Drake diagram is built
from, stacked over draws (``station.linear.plant_matrices``, ``control.dob.dob_estimator_matrices``)
or compiled as one loop over the draws (``montecarlo.compiled``: ``control.builder.control_law`` and ``position_laws``,
``physics.brush.brush_law``, ``physics.sensors.ir_sensor_law``, ``station.monitor.station_monitor_law``),
and the supervisor is ``SafetySupervisor.update_many``. The wiring is ``build_loop``'s; a step
follows Drake's discrete semantics (``Simulator``): at t_k = k T every output is evaluated from the
states x_k, the logs record them, and then every update due at t_k (the 1 kHz stages, the monitor
every ``monitor_period``, the IR sensors every ``ir.period``) is computed from the same values and
applied at once. The initialization event latches the operating point from the default states.

``tests/test_batched_loop.py`` holds it equal to the Drake loop draw by draw.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.symbolic import MakeVectorVariable

from ..analysis.metrics import force_metrics, force_spread
from ..config import ConfigError
from ..control.builder import control_law, position_laws
from ..control.dob import dob_estimator_matrices
from ..model.units import rpm_to_rad_s
from ..physics import kinematics
from ..physics.brush import brush_law
from ..physics.kinematics import nut_travel
from ..physics.sensors import ir_sensor_law, quantizer_law, sensor_noise_samples
from ..safety import SafetySupervisor
from ..station.common import initial_ir_reading
from ..station.linear import OUTPUT_ROWS, wall_faces_at_rest, plant_matrices
from ..station.monitor import station_monitor_law
from . import batched
from .compiled import CompiledLaw, ends_from_nuts_many
from .fused import fused_loop


def _discrete(state, inputs, dynamics, output, parameters=()):
    """(update law, output law) of a discrete system's (state, input, dynamics, output), both over
    [state, inputs, parameters]."""
    variables = list(state) + list(inputs) + list(parameters)
    return CompiledLaw(dynamics, variables), CompiledLaw(output, variables)


def batchable(run) -> str:
    """Why ``run`` (a ``RunConfig``) cannot run on the batched engine, or '' if it can."""
    station = run.station
    if station.kind != "linear":
        return f"the {station.kind} station runs on Drake only"
    if station.linear.kinematics != "linearised":
        return "linear.kinematics: exact runs on Drake only"
    T = station.control_period
    if station.time_step != T or run.controller.control_period != T:
        return "the plant, the controller and the sensors must share one period"
    for name, period in (("monitor_period", station.monitor_period), ("ir.period", station.ir.period)):
        every = round(period / T)
        j = np.arange(int(run.scenario.duration / period) + 2)
        if every < 1 or np.any(j * period != (j * every) * T):   # Drake's event times: k period, coinciding
            return f"station.{name} {period} s is not a whole number of control periods"
    return ""


def controller_key(run):
    """The controller a draw runs: its design with the brush stage in force applied (draws of other
    brush speeds that pick the same stage run the same controller)."""
    return dataclasses.replace(run.controller.scheduled(), brush_rpm=None)


def batch_key(run) -> str:
    """What the draws of one batch share (``BatchedLoop``): the controller, the supervisor (and
    under it the scenario's duration and window), the geometry and the sensors' structure."""
    station = run.station
    timing = (run.scenario.duration, tuple(run.scenario.metrics_window)) if run.safety is not None else None
    return repr((controller_key(run), run.safety, timing, station.geometry, station.monitor_period, station.ir,
                 station.load_cell.resolution, station.load_cell.capacity))


def run_grouped(runs, metrics: bool = True) -> list:
    """Each of ``runs`` (RunConfigs, or None) on the batched engine, those of one ``batch_key`` in
    one batch: per run, (its batch's ``BatchResult``, its column), or None where it is to run on
    Drake (None given, not ``batchable``, or its batch raised). ``metrics`` False: the results'
    ``metrics`` left to ``BatchResult.metrics_of``."""
    out, groups = [None] * len(runs), {}
    for k, run in enumerate(runs):
        if run is not None and not batchable(run):
            groups.setdefault(batch_key(run), []).append(k)
    for members in groups.values():
        try:
            result = BatchedLoop([runs[k] for k in members]).run(metrics=metrics)
        except Exception:   # noqa: BLE001 - the Drake engine runs them one by one, and says what breaks
            continue
        for n, k in enumerate(members):
            out[k] = (result, n)
    return out


def _same(runs, what, value):
    values = {repr(value(r)) for r in runs}
    if len(values) != 1:
        raise ConfigError(f"batched engine: the draws of a batch must share {what}, got {sorted(values)}")
    return value(runs[0])


@dataclasses.dataclass
class BatchResult:
    """Per draw: ``metrics`` (``force_metrics`` of the true force over its scenario's window),
    ``took_over`` and the OR of the supervisor's reasons; with ``record``, the logs (K + 1, N, ...)
    of every step. ``metrics_of`` gives one draw's, of the true force or of the load cells'
    readings."""
    metrics: list
    took_over: np.ndarray
    reason: np.ndarray
    t: np.ndarray
    log: dict
    traces: dict = dataclasses.field(default_factory=dict, repr=False)   # force, measured (N, K + 1, 2)
    windows: list = dataclasses.field(default_factory=list, repr=False)  # (steps, reference, window) per draw

    def metrics_of(self, n: int, measured: bool = False, spread: bool = False) -> dict:
        """Draw n's ``force_metrics``, or with ``spread`` its ``force_spread`` (max_min, std) only."""
        steps, reference, window = self.windows[n]
        trace = self.traces["measured" if measured else "force"][n, :steps + 1]
        if spread:
            return force_spread(self.t[:steps + 1], trace, window)
        return force_metrics(self.t[:steps + 1], trace, reference, window)


class BatchedLoop:
    """The closed loops of ``runs`` (RunConfigs of one scenario, mode and controller), ready to run."""

    def __init__(self, runs):
        runs = list(runs)
        if not runs:
            raise ConfigError("batched engine: no draw to run")
        for run in runs:
            why = batchable(run)
            if why:
                raise ConfigError(f"batched engine: {why}; use --engine drake")
        self.runs = runs
        self.controller = _same(runs, "one controller", controller_key)
        self.safety = _same(runs, "one supervisor", lambda r: r.safety)   # None: unsupervised
        if self.safety is not None:   # the supervised loop steps every draw at once
            _same(runs, "the scenario's duration and window", lambda r: (r.scenario.duration,
                                                                          tuple(r.scenario.metrics_window)))
        self.scenario = max((r.scenario for r in runs), key=lambda sc: sc.duration)
        first = runs[0].station
        self.T = first.control_period
        geom = first.load_geometry()
        _same(runs, "the geometry and sensors", lambda r: (r.station.geometry, r.station.monitor_period, r.station.ir,
                                                           r.station.load_cell.resolution, r.station.load_cell.capacity))
        self.geom = geom
        self.mode = self.controller.mode
        self._build_laws(first)
        self._build_draws()

    def _build_laws(self, first):
        cfg, geom = self.controller, self.geom
        inputs, outputs, layout = control_law(cfg, cfg.impedance_gains())
        self.n_law = max(rows.stop for rows in layout.values())
        self.with_dob = self.mode != "ftic"
        (pose_in, pose_out), (rows_in, rows_out), (pos_in, pos_out) = position_laws(cfg, geom, self.with_dob)
        amp, phase, sin_phase = (MakeVectorVariable(2, name) for name in ("amp", "phase", "sin_phase"))
        state, inp, dyn, out = brush_law(amp, phase, sin_phase, self.T)
        brush_inputs = list(state) + list(inp) + list(amp) + list(phase) + list(sin_phase)
        self._laws = {"brush_output": (out, brush_inputs), "brush_update": (dyn, brush_inputs),
                      "control": (outputs, inputs), "pose": (pose_out, pose_in), "target": (rows_out, rows_in),
                      "position": (pos_out, pos_in)}
        resolution = first.load_cell.resolution
        u = MakeVectorVariable(2, "u")
        self.quantizer = (quantizer_law(u, resolution), u) if resolution > 0 else None
        if self.quantizer is not None:
            self._laws["quantizer"] = self.quantizer
        d0 = MakeVectorVariable(4, "d0")
        self._sensor_laws = (ir_sensor_law(first.ir, d0), d0,
                             station_monitor_law(nut_travel(geom), first.load_cell.capacity))
        self.monitor_every = round(first.monitor_period / self.T)
        self.ir_every = round(first.ir.period / self.T)
        self.supervisor = None if self.safety is None else \
            SafetySupervisor(geom, self.safety, self.T, kinematics.inverse(geom, *first.initial_pose))

    def laws(self) -> dict:
        """{name: (outputs, inputs)} of the loop's laws at the control rate (the fused loop's)."""
        return dict(self._laws)

    def _compile_laws(self):
        """The laws as ``CompiledLaw``s, for the supervised array loop."""
        if hasattr(self, "control"):
            return
        law = {name: CompiledLaw(*exprs) for name, exprs in self._laws.items()}
        self.control, self.pose, self.target, self.position = (law[n] for n in ("control", "pose", "target", "position"))
        self.brush_output, self.brush_update = law["brush_output"], law["brush_update"]
        self.quantize = law.get("quantizer")
        (ir, d0, monitor) = self._sensor_laws
        self.ir_update, self.ir_output = _discrete(*ir, parameters=d0)
        self.monitor_update, self.monitor_output = _discrete(*monitor)

    def _build_draws(self):
        runs, T, geom = self.runs, self.T, self.geom
        self.draw_steps = np.array([int(round(r.scenario.duration / T)) for r in runs])
        self.steps = int(self.draw_steps.max())
        self.t = np.arange(self.steps + 1) * T
        plant = batched.stack(plant_matrices(r.station, geom, False) for r in runs)
        self.plant, self.x_plant = batched.Affine(plant), plant[6]
        self.nx, self.ny, self.n_brush, self.rows = self.x_plant.shape[1], plant[5].shape[1], 2, OUTPUT_ROWS
        self.q_start = np.array([kinematics.inverse(geom, *r.station.initial_pose) for r in runs])
        self.stage_code = None   # the fused loop's code of the affine stages, made when first asked
        dob = dob_estimator_matrices(self.controller.dob, T) if self.with_dob else None
        self.dob = batched.Affine(dob) if dob else None
        self.n_dob = dob[0].shape[0] if dob else 0
        brush = []
        for r in runs:
            cfg = r.station.brush
            amp = cfg.amplitudes if cfg.active else np.zeros(2)
            phase = np.asarray(cfg.side_phase, float)
            brush.append(np.r_[amp, phase, [math.sin(p) for p in phase]])
        self.brush = np.array(brush)
        self.omega = np.array([[rpm_to_rad_s(r.scenario.brush_rpm)] for r in runs])
        self.d0 = np.array([initial_ir_reading(r.station, wall_faces_at_rest(r.station, geom)) for r in runs])
        self.noise_lc, self.noise_ir = [], []
        for r in runs:
            s = r.station
            (lc_breaks, lc), (ir_breaks, ir) = sensor_noise_samples(s.control_period, s.ir.period, s.noise_horizon,
                                                                    s.noise_seed)
            self.noise_lc.append(_held(lc_breaks, lc, self.t))
            self.noise_ir.append(_held(ir_breaks, ir, self.t[::self.ir_every]))
        self.noise_lc = np.stack(self.noise_lc)     # (N, K + 1, 2)
        self.noise_ir = np.stack(self.noise_ir)
        self.wall = np.stack([_first_order_hold(*r.scenario.disturbance.samples(r.scenario.duration, T),
                                                self.t[:k + 1], len(self.t)) for r, k in zip(runs, self.draw_steps)])
        self.reference = np.array([[r.scenario.force_reference] * 2 for r in runs])

    def _latch(self, q, measured):
        """The operating point of ``signals.OperatingPoint.Latch`` per draw: (force (4, N), nuts (2, N),
        pose (4, N))."""
        f = np.where(np.isfinite(measured), measured, 0.0)
        pose = []
        for qk in q.T:
            if not np.all(np.isfinite(qk)):
                raise RuntimeError(f"controller started with non-finite nut positions {qk}")
            x = kinematics.forward(self.geom, *qk)
            pose.append(list(x) + list(kinematics.ends_from_pose(self.geom, *x)))
        return np.vstack([f, self.reference.T]), q.copy(), np.array(pose).T

    def run(self, record: bool = False, progress=None, metrics: bool = True) -> BatchResult:
        """Advance every draw to its scenario's end; ``progress(t)`` is told the simulated time
        every 0.5 s (unsupervised: once, at the end); ``metrics`` False leaves them out (a benchmark
        of the loop alone). Unsupervised draws run as one compiled function (``fused.fused_loop``),
        supervised ones as array steps (``_run_supervised``)."""
        N = len(self.runs)
        if self.supervisor is None:
            fused = fused_loop(self)
            q, measured = fused.first_outputs(self)
            op_force, q0, op_pose = self._latch(q.T, measured.T)
            force, measured = fused.run(self, op_force.T, q0.T, op_pose.T)
            modes = reasons = np.zeros((self.steps + 1, N))
            if progress is not None:
                progress(self.scenario.duration)
        else:
            force, measured, modes, reasons = self._run_supervised(progress)
        log = {}
        if record:
            log = {"force": force.transpose(1, 0, 2), "force_measured": measured.transpose(1, 0, 2),
                   "safety_mode": modes, "safety_reason": reasons}
        windows = [(k, r.scenario.force_reference, r.scenario.metrics_window) for r, k in zip(self.runs, self.draw_steps)]
        result = BatchResult([], (modes > 0).any(axis=0), np.bitwise_or.reduce(reasons.astype(np.int64), axis=0),
                             self.t, log, {"force": force, "measured": measured}, windows)
        if metrics:
            result.metrics = [result.metrics_of(n) for n in range(N)]
        return result

    def _run_supervised(self, progress=None):
        """(force, measured (N, K + 1, 2), the supervisor's mode and reason (K + 1, N)) of the
        supervised draws, every draw stepped at once: signals are (size, N) arrays, one column per
        draw."""
        self._compile_laws()
        N, T = len(self.runs), self.T
        x = self.x_plant.T.copy()
        phi, x_ir, flags = np.zeros((1, N)), np.zeros((4, N)), np.zeros((3, N))
        law, pos, x_dob = np.zeros((self.n_law, N)), np.zeros((9, N)), np.zeros((self.n_dob, N))
        sup = np.vstack([np.zeros((4, N)), self.q_start.T, self.q_start.T])   # SafetySupervisor's default state
        bound = self.controller.dob.max_estimate
        rows = OUTPUT_ROWS
        forces, measures = np.empty((N, self.steps + 1, 2)), np.empty((N, self.steps + 1, 2))
        modes, reasons = np.zeros((self.steps + 1, N)), np.zeros((self.steps + 1, N))
        op_force = op_pose = q0 = None
        omega, brush, d0, reference = self.omega.T.copy(), self.brush.T.copy(), self.d0.T.copy(), self.reference.T.copy()
        operator, no_input = np.ones((1, N)), np.zeros((8, N))
        every = round(0.5 / T)
        for k in range(self.steps + 1):
            b = self.brush_output(phi, omega, brush)
            u = np.vstack([sup[4:6], self.wall[:, k].T, b, self.noise_lc[:, k].T])
            y = self.plant.output(x, u)
            q, force, pose_wall, measured = (y[rows[n]] for n in ("nut_position", "true_force", "pose_and_wall",
                                                                 "force_measured"))
            if self.quantize is not None:
                measured = self.quantize(measured)
            if k == 0 or (k - 1) % self.ir_every == 0:   # a slower stage's output changes with its state only
                ir = self.ir_output(x_ir, no_input, d0)
            if k == 0 or (k - 1) % self.monitor_every == 0:
                status = self.monitor_output(flags, no_input[:4])
            if op_force is None:   # the initialization event: the operating point, from the default states
                op_force, q0, op_pose = self._latch(q, measured)
            hold = sup[0:1]
            c = self.control(reference, measured, hold, op_force, pos[6:8], law)
            law_next, dh = c[:self.n_law], c[self.n_law:self.n_law + 2]
            if self.with_dob:
                u_dob = np.vstack([law[2:4], pos[4:6]])
                d_hat = np.clip(self.dob.output(x_dob, u_dob), -bound, bound)
                pose_rows = self.pose(dh, d_hat, op_pose)
            else:
                pose_rows = self.pose(dh, op_pose)
            pos_next = self.position(self.target(pose_rows), q, hold, law[8:9], q0, op_pose, pos)
            command = q0 + pos[0:2]
            modes[k], reasons[k] = sup[0], sup[1]
            forces[:, k], measures[:, k] = force.T, measured.T
            if k == self.steps:
                break
            # every update due at t_k, from the values above, applied at once
            x = self.plant.step(x, u)
            phi = self.brush_update(phi, omega, brush)
            if k % self.ir_every == 0:
                x_ir = self.ir_update(x_ir, np.vstack([pose_wall, self.noise_ir[:, k // self.ir_every].T]), d0)
            if k % self.monitor_every == 0:
                flags = self.monitor_update(flags, np.vstack([q, measured]))
            sup = self.supervisor.update_many(sup, command, q, measured, ir, status, operator, ends_from_nuts_many)
            if self.with_dob:
                x_dob = self.dob.step(x_dob, u_dob)
            law, pos = law_next, pos_next
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) * T)
        return forces, measures, modes, reasons


def _first_order_hold(breaks, values, t, rows=None) -> np.ndarray:
    """(len(t), 2): ``values`` (len(breaks), 2) interpolated linearly at the times ``t``, as a
    ``FirstOrderHold`` ``PiecewisePolynomial`` (the wall's ``TrajectorySource``) evaluates it: the
    segment holding t (a break starts its segment), v0 + (v1 - v0) / (b1 - b0) (t - b0); with
    ``rows``, padded with NaN to that many (past a shorter draw's end)."""
    i = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    b0 = breaks[i]
    v0, v1 = values[i], values[i + 1]
    out = v0 + (v1 - v0) / (breaks[i + 1] - b0)[:, None] * (t - b0)[:, None]
    return out if rows is None else np.vstack([out, np.full((rows - len(t), out.shape[1]), np.nan)])


def _held(breaks, values, t) -> np.ndarray:
    """(len(t), rows): ``values`` (rows, n) held from each break to the next (a ``ZeroOrderHold``
    ``PiecewisePolynomial`` at the times ``t``; past the last break, the last segment's)."""
    index = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    return values[:, index].T
