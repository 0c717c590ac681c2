"""Safety supervisor between the controller and any station (thesis Sec. 2.2.3-2.4).

It passes the controller's nut command through while all is well, clamped to the nut travel and
the drives' speed. On a cause for concern it takes over at once: it holds the controller
(``controller.hold``: the force error seen by FTIC, DOB and SMC is zero, the command frozen) and
retracts the unit toward x1_min at the allowed speed, then holds there. Causes:

- station.status with DRIVE_FAULT, COMMUNICATION, STALE_SENSOR or NONFINITE (latched until the
  cause has been clear for ``clear_time``; drive and bus faults need a restart),
- a non-finite force sample, a force above the limit (``force_factor`` x F_ref, never above the
  load cell's capacity): OVERLOAD,
- an IR reading below ``ir_obstacle`` (an obstacle or a near collision; Sec. 2.4 raises the
  unit at obstacles): OBSTACLE,
- the operator's cleaning switch off: OPERATOR_OFF.

When the cause has cleared (and the operator's switch is on), it returns to the pose where the
controller was held over ``return_time`` and releases the controller, which then ramps the force
back (the controller's reference ramp). The reason is on ``safety.status``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer

from .model import thesis
from .physics import kinematics
from .physics.kinematics import nut_travel
from .status import Status

RUN, RETRACT, RETURN = 0.0, 1.0, 2.0
LATCHING = Status.DRIVE_FAULT | Status.COMMUNICATION
STATION_CAUSES = Status.DRIVE_FAULT | Status.COMMUNICATION | Status.STALE_SENSOR | Status.NONFINITE | Status.OVERLOAD
_LATCHING, _NONFINITE, _OVERLOAD = int(LATCHING), int(Status.NONFINITE), int(Status.OVERLOAD)
_OBSTACLE, _OPERATOR_OFF = int(Status.OBSTACLE), int(Status.OPERATOR_OFF)


@dataclasses.dataclass
class SafetyConfig:
    force_reference: float = thesis.FORCE_REFERENCE
    force_factor: float = 2.0
    load_cell_capacity: float = 196.0
    ir_obstacle: float = 0.11
    max_nut_speed: float = 0.1
    clear_time: float = 0.5
    return_time: float = 1.0

    @property
    def force_limit(self) -> float:
        return min(self.force_factor * self.force_reference, self.load_cell_capacity)


class SafetySupervisor(LeafSystem):
    """State [mode, reason, clear_timer, return_progress, q_safe (2), q_hold (2)]."""

    def __init__(self, geom, config: SafetyConfig, period: float, initial_position):
        super().__init__()
        self._cfg = config
        self._T = period
        self._geom = geom
        self._lo, self._hi = (list(v) for v in nut_travel(geom, margin=0.0))
        self._retract = list(kinematics.inverse(geom, geom.x1_min, 0.0))
        self._step = config.max_nut_speed * period
        self._held_ends = {}
        self._inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in (
            ("controller_command", 2), ("position_measured", 2), ("force_measured", 2), ("ir", 4),
            ("station_status", 1), ("operator_on", 1))}
        self._ports = tuple(self._inputs.values())   # in the order above; Update reads only what it needs
        self._causes_mask = int(STATION_CAUSES)
        q0 = list(initial_position)
        self._state = self.DeclareDiscreteState(np.array([RUN, 0.0, 0.0, 0.0] + q0 + q0))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("state", self._state)

    def causes(self, force, ir, station_status, operator_on) -> int:
        """The cause flags (``Status``) of one sample, as an int (plain-int arithmetic: this runs
        at the control rate)."""
        reason = int(station_status) & self._causes_mask
        if not all(math.isfinite(f) for f in force):
            reason |= _NONFINITE
        else:
            limit = self._cfg.force_limit
            if any(f > limit for f in force):   # compression: a brush cannot pull
                reason |= _OVERLOAD
        obstacle = self._cfg.ir_obstacle
        if any(d < obstacle and math.isfinite(d) for d in ir):
            reason |= _OBSTACLE
        if operator_on < 0.5:
            reason |= _OPERATOR_OFF
        return reason

    def _obstacle_at_hold(self, ir, q_now, q_hold) -> bool:
        """Would an IR sensor read below the obstacle distance back at the held pose?

        Sensors 1, 2 look from side 1, sensors 3, 4 from side 2; the pads come back by
        h(q_hold) - h(q_now)."""
        try:
            h_hold, h_now = self._ends(q_hold), kinematics.ends_from_nuts(self._geom, *q_now)
        except ValueError:
            return True
        travel = (h_hold[0] - h_now[0], h_hold[0] - h_now[0], h_hold[1] - h_now[1], h_hold[1] - h_now[1])
        return any(math.isfinite(d) and d - t < self._cfg.ir_obstacle for d, t in zip(ir, travel))

    def _ends(self, q):
        """``kinematics.ends_from_nuts`` of the held nut positions, kept while they are held."""
        key = (float(q[0]), float(q[1]))
        if key not in self._held_ends:
            if len(self._held_ends) > 4096:
                self._held_ends.clear()
            self._held_ends[key] = kinematics.ends_from_nuts(self._geom, *key)
        return self._held_ends[key]

    def _limit(self, target, last):
        out = []
        for v, p, lo, hi in zip(target, last, self._lo, self._hi):
            v = min(max(v, lo), hi) if math.isfinite(v) else p
            out.append(p + max(-self._step, min(self._step, v - p)))
        return out

    def Update(self, context, state):
        x = context.get_discrete_state(self._state).get_value().tolist()
        mode, reason, timer, progress = x[0:4]
        q_safe, q_hold = x[4:6], x[6:8]
        command, position, force, ir, station_status, operator_on = self._ports
        ir = ir.Eval(context).tolist()
        now = self.causes(force.Eval(context).tolist(), ir, station_status.Eval(context)[0], operator_on.Eval(context)[0])
        latched = int(reason) & _LATCHING
        if mode == RUN:
            if now:
                mode, reason, timer = RETRACT, float(now), 0.0
                q_hold = list(q_safe)
                target = self._retract
            else:
                target = command.Eval(context).tolist()
        elif mode == RETRACT:
            reason = float(int(reason) | now)
            if not now and self._obstacle_at_hold(ir, position.Eval(context).tolist(), q_hold):
                now = int(Status.OBSTACLE)   # the way back is not clear yet
            timer = 0.0 if now else timer + self._T
            target = self._retract
            if timer >= self._cfg.clear_time and not latched:
                mode, progress, reason = RETURN, 0.0, 0.0
        else:   # RETURN: back to where the controller was held, then release it
            if now:
                mode, reason, timer = RETRACT, float(now), 0.0
                target = self._retract
            else:
                progress = min(1.0, progress + self._T / self._cfg.return_time)
                target = q_hold
                if progress >= 1.0 and max(abs(a - b) for a, b in zip(q_safe, q_hold)) < 1e-6:
                    mode = RUN
                    target = command.Eval(context).tolist()
        q_safe = self._limit(target, q_safe)
        state.get_mutable_vector(self._state).SetFromVector([mode, reason, timer, progress] + q_safe + q_hold)


    def update_many(self, x, command, position, force, ir, station_status, operator_on, ends=None) -> np.ndarray:
        """``Update`` for many draws at once (the batched engine, ``montecarlo.batched_loop``): x
        (8, N) states and the inputs (size, N), one column per draw; returns the next states. Branch
        for branch the rules of ``causes``, ``Update`` and ``_limit`` (a test holds the two equal
        on random states); ``_obstacle_at_hold`` runs for the draws retracting without a cause,
        with ``ends`` (``montecarlo.compiled.ends_from_nuts_many``) for their pads, if given."""
        mode, q_safe, q_hold = x[0], x[4:6], x[6:8]
        now = station_status[0].astype(np.int64) & self._causes_mask
        finite = np.isfinite(force).all(axis=0)
        now |= np.where(~finite, _NONFINITE, np.where((force > self._cfg.force_limit).any(axis=0), _OVERLOAD, 0))
        now |= np.where((np.isfinite(ir) & (ir < self._cfg.ir_obstacle)).any(axis=0), _OBSTACLE, 0)
        now |= np.where(operator_on[0] < 0.5, _OPERATOR_OFF, 0)
        busy = (now != 0) | (mode != RUN)
        if not busy.all():   # a draw running with no cause passes the command on, limited
            out = np.vstack([x[:4], self._limit_many(command, q_safe), q_hold])
            if busy.any():   # the others by the rules below, on their columns only
                k = np.flatnonzero(busy)
                out[:, k] = self._update_busy(x[:, k], command[:, k], position[:, k], ir[:, k], now[k], ends)
            return out
        return self._update_busy(x, command, position, ir, now, ends)

    def _update_busy(self, x, command, position, ir, now, ends=None) -> np.ndarray:
        """``update_many``'s rules for draws with a cause or out of RUN, given their causes ``now``."""
        mode, reason, timer, progress = x[0], x[1], x[2], x[3]
        q_safe, q_hold = x[4:6], x[6:8]
        latched = reason.astype(np.int64) & _LATCHING
        retract = np.asarray(self._retract, float)[:, None]
        run, back, ret = mode == RUN, mode == RETRACT, mode == RETURN
        start = run & (now != 0)                     # RUN: a cause takes over
        blocked = np.zeros(len(mode), bool)          # RETRACT: back once clear for clear_time
        asked = self._may_be_blocked(back & (now == 0), ir, position, q_hold)
        blocked[asked] = self._obstacle_at_hold_many(ir[:, asked], position[:, asked], q_hold[:, asked], ends)
        now_back = np.where(blocked, now | int(Status.OBSTACLE), now)
        reason = np.where(back, (reason.astype(np.int64) | now).astype(float), reason)
        timer = np.where(back, np.where(now_back != 0, 0.0, timer + self._T), timer)
        cleared = back & (timer >= self._cfg.clear_time) & (latched == 0)
        again = ret & (now != 0)                     # RETURN: a cause retracts again; else back, then RUN
        going = ret & (now == 0)
        progress = np.where(going, np.minimum(1.0, progress + self._T / self._cfg.return_time), progress)
        arrived = going & (progress >= 1.0) & (np.abs(q_safe - q_hold).max(axis=0) < 1e-6)
        q_hold = np.where(start, q_safe, q_hold)
        takeover = start | again
        reason = np.where(takeover, now.astype(float), np.where(cleared, 0.0, reason))
        timer = np.where(takeover, 0.0, timer)
        progress = np.where(cleared, 0.0, progress)
        target = np.where(takeover | back, retract, np.where(going & ~arrived, q_hold, command))
        mode = np.where(takeover, RETRACT, np.where(cleared, RETURN, np.where(arrived, RUN, mode)))
        return np.vstack([mode, reason, timer, progress, self._limit_many(target, q_safe), q_hold])

    def _obstacle_at_hold_many(self, ir, position, q_hold, ends) -> np.ndarray:
        """``_obstacle_at_hold`` of each column, its pads' distances now from ``ends`` where it
        gives them (the same operations, compiled), else from ``kinematics.ends_from_nuts``."""
        out = np.zeros(ir.shape[1], bool)
        h_now, ok = ends(self._geom, position) if ends is not None and ir.shape[1] else (None, np.zeros(ir.shape[1], bool))
        for k in range(ir.shape[1]):
            if not ok[k]:
                out[k] = self._obstacle_at_hold(ir[:, k].tolist(), position[:, k].tolist(), q_hold[:, k].tolist())
                continue
            try:
                h_hold = self._ends(q_hold[:, k])
            except ValueError:
                out[k] = True
                continue
            travel = (h_hold[0] - h_now[0, k], h_hold[0] - h_now[0, k], h_hold[1] - h_now[1, k], h_hold[1] - h_now[1, k])
            out[k] = any(math.isfinite(d) and d - t < self._cfg.ir_obstacle for d, t in zip(ir[:, k].tolist(), travel))
        return out

    def _may_be_blocked(self, asked, ir, position, q_hold):
        """The draws of ``asked`` for which ``_obstacle_at_hold`` must run: the others have every IR
        reading NaN or farther than the obstacle distance plus the farthest the pads can come back
        (``travel_bound`` times the nuts' way back), with both nut positions in their travel."""
        lo, hi = np.asarray(self._lo, float)[:, None], np.asarray(self._hi, float)[:, None]
        inside = ((position >= lo) & (position <= hi) & (q_hold >= lo) & (q_hold <= hi)).all(axis=0)
        reach = self.travel_bound() * np.abs(q_hold - position).max(axis=0)
        clear = (~np.isfinite(ir) | (ir - reach >= self._cfg.ir_obstacle)).all(axis=0)
        return np.flatnonzero(asked & ~(inside & clear))

    def travel_bound(self) -> float:
        """Twice the largest row sum of |dh/dq| (``kinematics.ends_jacobian_q``) over a grid of the
        workspace: no pad moves farther than this times the largest nut move (m per m)."""
        if not hasattr(self, "_travel_bound"):
            g = self._geom
            self._travel_bound = 2.0 * max(
                float(np.abs(kinematics.ends_jacobian_q(g, *kinematics.inverse(g, x1, x2), pose=(x1, x2))).sum(axis=1).max())
                for x1 in np.linspace(g.x1_min, g.x1_max, 9) for x2 in np.linspace(-g.x2_max, g.x2_max, 9))
        return self._travel_bound

    def _limit_many(self, target, last) -> np.ndarray:
        """``_limit`` for (2, N) targets and last commands."""
        lo, hi = np.asarray(self._lo, float)[:, None], np.asarray(self._hi, float)[:, None]
        v = np.where(np.isfinite(target), np.minimum(np.maximum(target, lo), hi), last)
        return last + np.maximum(-self._step, np.minimum(self._step, v - last))


SUPERVISOR_STATE = {"mode": slice(0, 1), "reason": slice(1, 2), "clear_timer": slice(2, 3), "return_progress": slice(3, 4),
                    "position_command": slice(4, 6), "held_position": slice(6, 8)}


def add_supervisor(builder, station, controller, geom, config: SafetyConfig, period: float, initial_position,
                   operator_port=None):
    """Wire the supervisor between ``controller`` and ``station``; returns the supervisor.

    The controller must have been built with ``hold_input=True``. ``operator_port``: the cleaning
    on/off signal (1 = on); constant on when None."""

    sup = builder.AddNamedSystem("safety", SafetySupervisor(geom, config, period, initial_position))
    builder.Connect(controller.GetOutputPort("ball_screw.position_command"), sup.GetInputPort("controller_command"))
    for port, name in (("ball_screw.position_measured", "position_measured"), ("load_cell.force_measured", "force_measured"),
                       ("ir.distance_measured", "ir"), ("station.status", "station_status")):
        builder.Connect(station.GetOutputPort(port), sup.GetInputPort(name))
    if operator_port is None:
        operator_port = builder.AddNamedSystem("operator_on", ConstantVectorSource([1.0])).get_output_port()
    builder.Connect(operator_port, sup.GetInputPort("operator_on"))
    rows = list(SUPERVISOR_STATE.values())
    demux = builder.AddNamedSystem("safety_outputs", Demultiplexer([r.stop - r.start for r in rows]))
    builder.Connect(sup.get_output_port(0), demux.get_input_port(0))
    port = {name: demux.get_output_port(i) for i, name in enumerate(SUPERVISOR_STATE)}
    builder.Connect(port["position_command"], station.GetInputPort("ball_screw.position_command"))
    builder.Connect(port["mode"], controller.GetInputPort("controller.hold"))
    sup.mode_port, sup.reason_port, sup.command_port = port["mode"], port["reason"], port["position_command"]
    return sup
