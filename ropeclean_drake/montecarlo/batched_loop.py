"""The batched engine: many draws of the (supervised) linear station's closed loop at once.

Each draw is a ``RunConfig`` (``scenarios.run_config``) as the Drake engine runs it: the same
mode, controller, supervisor and periods for every draw of a batch; its own scenario and duration,
plant in the band, contact, servo scales, initial pose, brush, wall, noise seed and load-cell noise.
Nothing here is a second copy of a law: the stages are the very matrices and expressions the Drake
diagram is built from, stacked over draws (``station.linear.plant_matrices``,
``control.dob.dob_estimator_matrices``) or taken as expressions (``control.builder.control_law``
and ``position_laws``, ``physics.brush.brush_law``, ``physics.sensors.ir_sensor_law``,
``station.monitor.station_monitor_law``), and the supervisor's rules are ``safety``'s own
functions; ``montecarlo.fused`` writes them, with ``build_loop``'s wiring, as one compiled loop.
A step follows Drake's discrete semantics (``Simulator``): at t_k = k T every output is evaluated
from the states x_k, the logs record them, and then every update due at t_k (the 1 kHz stages,
the monitor every ``monitor_period``, the IR sensors every ``ir.period``) is computed from the
same values and applied at once. The initialization event latches the operating point from the
default states.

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
from ..safety import supervisor_parameters
from ..station.common import initial_ir_reading
from ..station.linear import OUTPUT_ROWS, wall_faces_at_rest, plant_matrices
from ..station.monitor import station_monitor_law
from . import batched
from .fused import fused_loop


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
    """What the draws of one batch share (``BatchedLoop``): the controller, the supervisor, the
    geometry and the sensors' structure."""
    station = run.station
    return repr((controller_key(run), run.safety, station.geometry, station.monitor_period, station.ir,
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
            result = BatchedLoop([runs[k] for k in members]).run(metrics=metrics, partial=True)
        except Exception:   # noqa: BLE001 - the Drake engine runs them one by one, and says what breaks
            continue
        for n, k in enumerate(members):
            out[k] = None if result.undecided[n] else (result, n)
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
    undecided: np.ndarray = None   # draws the compiled supervisor left to Drake (``BatchedLoop.run``'s partial)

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
        if self.safety is not None:   # the supervisor's inputs: the IR sensors and the station's monitor
            d0 = MakeVectorVariable(4, "d0")
            ir_state, ir_input, ir_update, ir_output = ir_sensor_law(first.ir, d0)
            flags, monitor_input, monitor_update, monitor_output = station_monitor_law(nut_travel(geom),
                                                                                      first.load_cell.capacity)
            ir_inputs, monitor_inputs = list(ir_state) + list(ir_input) + list(d0), list(flags) + list(monitor_input)
            self._laws.update(ir_update=(ir_update, ir_inputs), ir_output=(ir_output, ir_inputs),
                              monitor_update=(monitor_update, monitor_inputs), monitor_output=(monitor_output, monitor_inputs))
        self.monitor_every = round(first.monitor_period / self.T)
        self.ir_every = round(first.ir.period / self.T)
        self.supervisor = None if self.safety is None else supervisor_parameters(geom, self.safety, self.T)

    def laws(self) -> dict:
        """{name: (outputs, inputs)} of the loop's laws at the control rate (the fused loop's)."""
        return dict(self._laws)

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

    def run(self, record: bool = False, progress=None, metrics: bool = True, partial: bool = False) -> BatchResult:
        """Advance every draw to its scenario's end, as one compiled function (``fused.fused_loop``);
        ``progress(t)`` is told the simulated time once, at the end; ``metrics`` False leaves them
        out (a benchmark of the loop alone). A draw whose supervisor the compiled rules leave
        undecided (``compiled.supervisor_source``; rare) raises, unless ``partial``:
        then it is in ``BatchResult.undecided``, its metrics NaN."""
        N = len(self.runs)
        fused = fused_loop(self)
        q, measured = fused.first_outputs(self)
        op_force, q0, op_pose = self._latch(q.T, measured.T)
        out = fused.run(self, op_force.T, q0.T, op_pose.T)
        undecided = out.get("undecided", np.zeros(N, bool))
        if undecided.any() and not partial:
            raise RuntimeError(f"batched engine: the supervisor of draws {np.flatnonzero(undecided).tolist()} needs "
                               "the forward kinematics' bracket, which runs in Python; use --engine drake")
        modes, reasons = (out[k].T if k in out else np.zeros((self.steps + 1, N)) for k in ("mode", "reason"))
        if progress is not None:
            progress(self.scenario.duration)
        log = {}
        if record:
            log = {"force": out["force"].transpose(1, 0, 2), "force_measured": out["measured"].transpose(1, 0, 2),
                   "safety_mode": modes, "safety_reason": reasons}
        windows = [(k, r.scenario.force_reference, r.scenario.metrics_window) for r, k in zip(self.runs, self.draw_steps)]
        result = BatchResult([], (modes > 0).any(axis=0), np.bitwise_or.reduce(reasons.astype(np.int64), axis=0),
                             self.t, log, {"force": out["force"], "measured": out["measured"]}, windows, undecided)
        if metrics:
            result.metrics = [result.metrics_of(n) for n in range(N)]
        return result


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
