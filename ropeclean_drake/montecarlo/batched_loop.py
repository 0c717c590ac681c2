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

from ..analysis.metrics import force_metrics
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


def _same(runs, what, value):
    values = {repr(value(r)) for r in runs}
    if len(values) != 1:
        raise ConfigError(f"batched engine: the draws of a batch must share {what}, got {sorted(values)}")
    return value(runs[0])


@dataclasses.dataclass
class BatchResult:
    """Per draw: ``metrics`` (``force_metrics`` over the scenario's window), ``took_over`` and the
    OR of the supervisor's reasons; with ``record``, the logs (K + 1, N, ...) of every step."""
    metrics: list
    took_over: np.ndarray
    reason: np.ndarray
    t: np.ndarray
    log: dict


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
        _same(runs, "the scenario's duration and window", lambda r: (r.scenario.duration, tuple(r.scenario.metrics_window)))
        self.scenario = runs[0].scenario
        self.controller = _same(runs, "one controller", controller_key)
        self.safety = _same(runs, "one supervisor", lambda r: r.safety)   # None: unsupervised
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
        self.control = CompiledLaw(outputs, inputs)
        self.with_dob = self.mode != "ftic"
        (pose_in, pose_out), (rows_in, rows_out), (pos_in, pos_out) = position_laws(cfg, geom, self.with_dob)
        self.pose, self.target, self.position = CompiledLaw(pose_out, pose_in), CompiledLaw(rows_out, rows_in), CompiledLaw(pos_out, pos_in)
        amp, phase, sin_phase = (MakeVectorVariable(2, name) for name in ("amp", "phase", "sin_phase"))
        state, inp, dyn, out = brush_law(amp, phase, sin_phase, self.T)
        self.brush_update, self.brush_output = _discrete(state, inp, dyn, out, list(amp) + list(phase) + list(sin_phase))
        d0 = MakeVectorVariable(4, "d0")
        self.ir_update, self.ir_output = _discrete(*ir_sensor_law(first.ir, d0), parameters=d0)
        self.monitor_update, self.monitor_output = _discrete(
            *station_monitor_law(nut_travel(geom), first.load_cell.capacity))
        resolution = first.load_cell.resolution
        u = MakeVectorVariable(2, "u")
        self.quantizer = CompiledLaw(quantizer_law(u, resolution), u) if resolution > 0 else None
        self.monitor_every = round(first.monitor_period / self.T)
        self.ir_every = round(first.ir.period / self.T)
        self.supervisor = None if self.safety is None else \
            SafetySupervisor(geom, self.safety, self.T, kinematics.inverse(geom, *first.initial_pose))

    def _build_draws(self):
        runs, T, geom = self.runs, self.T, self.geom
        self.steps = int(round(self.scenario.duration / T))
        self.t = np.arange(self.steps + 1) * T
        plant = batched.stack(plant_matrices(r.station, geom, False) for r in runs)
        self.plant, self.x_plant = batched.Affine(plant), plant[6]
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
        self.noise_lc = np.stack(self.noise_lc, axis=2)     # (K + 1, 2, N)
        self.noise_ir = np.stack(self.noise_ir, axis=2)
        self.wall = np.stack([_first_order_hold(*r.scenario.disturbance.samples(r.scenario.duration, T), self.t)
                              for r in runs], axis=2)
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
        """Advance every draw to the scenario's end; ``progress(t)`` is told the simulated time
        every 0.5 s; ``metrics`` False leaves them out (a benchmark of the loop alone). Signals are
        (size, N) arrays here, one column per draw."""
        N, T = len(self.runs), self.T
        x = self.x_plant.T.copy()
        phi, x_ir, flags = np.zeros((1, N)), np.zeros((4, N)), np.zeros((3, N))
        law, pos, x_dob = np.zeros((self.n_law, N)), np.zeros((9, N)), np.zeros((self.n_dob, N))
        q_start = np.array([kinematics.inverse(self.geom, *r.station.initial_pose) for r in self.runs]).T
        sup = np.vstack([np.zeros((4, N)), q_start, q_start])   # SafetySupervisor's default state
        bound = self.controller.dob.max_estimate
        rows = OUTPUT_ROWS
        start, end = self.scenario.metrics_window
        keep = (self.t >= start - 1e-9) & (self.t <= end + 1e-9)
        window, modes, reasons = [], np.zeros((self.steps + 1, N)), np.zeros((self.steps + 1, N))
        log = {}
        op_force = op_pose = q0 = None
        omega, brush, d0, reference = self.omega.T.copy(), self.brush.T.copy(), self.d0.T.copy(), self.reference.T.copy()
        operator, no_input, never_held = np.ones((1, N)), np.zeros((8, N)), np.zeros((1, N))
        every = round(0.5 / T)
        for k in range(self.steps + 1):
            b = self.brush_output(phi, omega, brush)
            u = np.vstack([sup[4:6], self.wall[k], b, self.noise_lc[k]])
            y = self.plant.output(x, u)
            q, force, pose_wall, measured = (y[rows[n]] for n in ("nut_position", "true_force", "pose_and_wall",
                                                                 "force_measured"))
            if self.quantizer is not None:
                measured = self.quantizer(measured)
            if k == 0 or (k - 1) % self.ir_every == 0:   # a slower stage's output changes with its state only
                ir = self.ir_output(x_ir, no_input, d0)
            if k == 0 or (k - 1) % self.monitor_every == 0:
                status = self.monitor_output(flags, no_input[:4])
            if op_force is None:   # the initialization event: the operating point, from the default states
                op_force, q0, op_pose = self._latch(q, measured)
            hold = sup[0:1] if self.supervisor else never_held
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
            if not self.supervisor:   # the command goes to the station itself (the station's outputs read none)
                u[0:2] = command
            modes[k], reasons[k] = sup[0], sup[1]
            if keep[k]:
                window.append(force.T)
            if record:
                for name, value in (("force", force), ("force_measured", measured), ("command", command),
                                    ("law", law), ("pos", pos), ("plant", x)):
                    log.setdefault(name, []).append(value.T)
            if k == self.steps:
                break
            # every update due at t_k, from the values above, applied at once
            x = self.plant.step(x, u)
            phi = self.brush_update(phi, omega, brush)
            if k % self.ir_every == 0:
                x_ir = self.ir_update(x_ir, np.vstack([pose_wall, self.noise_ir[k // self.ir_every]]), d0)
            if k % self.monitor_every == 0:
                flags = self.monitor_update(flags, np.vstack([q, measured]))
            if self.supervisor:
                sup = self.supervisor.update_many(sup, command, q, measured, ir, status, operator, ends_from_nuts_many)
            if self.with_dob:
                x_dob = self.dob.step(x_dob, u_dob)
            law, pos = law_next, pos_next
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) * T)
        window = np.stack(window, axis=1)   # (N, samples, 2)
        tw = self.t[keep]
        metrics = [force_metrics(tw, window[n], r.scenario.force_reference, self.scenario.metrics_window)
                   for n, r in enumerate(self.runs)] if metrics else []
        reason = np.bitwise_or.reduce(reasons.astype(np.int64), axis=0)
        if record:
            log = {name: np.stack(v) for name, v in log.items()}
            log.update(safety_mode=modes, safety_reason=reasons)
        return BatchResult(metrics, (modes > 0).any(axis=0), reason, self.t, log)


def _first_order_hold(breaks, values, t) -> np.ndarray:
    """(len(t), 2): ``values`` (len(breaks), 2) interpolated linearly at the times ``t``, as a
    ``FirstOrderHold`` ``PiecewisePolynomial`` (the wall's ``TrajectorySource``) evaluates it: the
    segment holding t (a break starts its segment), v0 + (v1 - v0) / (b1 - b0) (t - b0)."""
    i = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    b0 = breaks[i]
    v0, v1 = values[i], values[i + 1]
    return v0 + (v1 - v0) / (breaks[i + 1] - b0)[:, None] * (t - b0)[:, None]


def _held(breaks, values, t) -> np.ndarray:
    """(len(t), rows): ``values`` (rows, n) held from each break to the next (a ``ZeroOrderHold``
    ``PiecewisePolynomial`` at the times ``t``; past the last break, the last segment's)."""
    index = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    return values[:, index].T
