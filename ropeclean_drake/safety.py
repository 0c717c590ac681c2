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
RULE_CONSTANTS = ("RUN", "RETRACT", "RETURN", "_LATCHING", "_NONFINITE", "_OVERLOAD", "_OBSTACLE", "_OPERATOR_OFF")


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


# The supervisor's rules as plain-float functions: run as Python by ``SafetySupervisor.Update``
# and compiled as they are by the batched engine (``montecarlo.compiled.supervisor_source``): one
# source, the same operations. Their numbers are one parameter vector (``supervisor_parameters``,
# entries P_*); the pads' distances, which need the forward kinematics, are the caller's.
P_LIMIT, P_IR, P_PERIOD, P_CLEAR, P_RETURN, P_STEP, P_LO, P_HI, P_RETRACT, P_CAUSES = 0, 1, 2, 3, 4, 5, 6, 8, 10, 12
P_B, P_L, P_D, P_TOL, P_TWO = 13, 14, 15, 16, 17


def supervisor_causes(force, ir, station_status, operator_on, p) -> int:
    """The cause flags (``Status``) of one sample, as an int: the station's causes, a non-finite
    force or one above the limit (compression: a brush cannot pull), an IR reading below the
    obstacle distance, the operator's switch off."""
    reason = int(station_status) & int(p[P_CAUSES])
    if not (math.isfinite(force[0]) and math.isfinite(force[1])):
        reason |= _NONFINITE
    elif force[0] > p[P_LIMIT] or force[1] > p[P_LIMIT]:
        reason |= _OVERLOAD
    for i in range(4):
        if ir[i] < p[P_IR] and math.isfinite(ir[i]):
            reason |= _OBSTACLE
            break
    if operator_on < 0.5:
        reason |= _OPERATOR_OFF
    return reason


def obstacle_on_way_back(ir, hold_1, hold_2, now_1, now_2, p) -> bool:
    """Would an IR sensor read below the obstacle distance back at the held pose? Sensors 1, 2 look
    from side 1, sensors 3, 4 from side 2; the pads come back by h(q_hold) - h(q_now), given as
    the pads' distances at the held and the present nut positions."""
    for i in range(4):
        travel = hold_1 - now_1 if i < 2 else hold_2 - now_2
        if math.isfinite(ir[i]) and ir[i] - travel < p[P_IR]:
            return True
    return False


def supervisor_mode(x, now, blocked, p, out) -> bool:
    """The mode's rules (module docstring) for state ``x`` [mode, reason, clear_timer,
    return_progress, q_safe (2), q_hold (2)] with the causes ``now`` and, when retracting without
    a cause, whether the way back is ``blocked``: writes the next mode, reason, timer, progress and
    q_hold into out[0:4] and out[6:8] and the target (the retract pose or q_hold) into out[4:6];
    returns True where the target is the controller's command instead."""
    mode, reason, timer, progress = x[0], x[1], x[2], x[3]
    hold_1, hold_2 = x[6], x[7]
    latched = int(reason) & _LATCHING
    command = False
    to_hold = False
    if mode == RUN:
        if now:
            mode, reason, timer = RETRACT, float(now), 0.0
            hold_1, hold_2 = x[4], x[5]
        else:
            command = True
    elif mode == RETRACT:
        reason = float(int(reason) | now)
        if not now and blocked:
            now = _OBSTACLE   # the way back is not clear yet
        timer = 0.0 if now else timer + p[P_PERIOD]
        if timer >= p[P_CLEAR] and not latched:
            mode, progress, reason = RETURN, 0.0, 0.0
    else:   # RETURN: back to where the controller was held, then release it
        if now:
            mode, reason, timer = RETRACT, float(now), 0.0
        else:
            progress = min(1.0, progress + p[P_PERIOD] / p[P_RETURN])
            to_hold = True
            if progress >= 1.0 and max(abs(x[4] - hold_1), abs(x[5] - hold_2)) < 1e-6:
                mode = RUN
                command = True
    out[0], out[1], out[2], out[3], out[6], out[7] = mode, reason, timer, progress, hold_1, hold_2
    out[4], out[5] = (hold_1, hold_2) if to_hold else (p[P_RETRACT], p[P_RETRACT + 1])
    return command


def limit_command(x, p, out) -> None:
    """out[4:6], the target, clamped to the nut travel (a non-finite one holds the last command
    x[4:6]) and moved at most ``max_nut_speed`` x period from the last command."""
    for i in range(2):
        v, last = out[4 + i], x[4 + i]
        v = min(max(v, p[P_LO + i]), p[P_HI + i]) if math.isfinite(v) else last
        out[4 + i] = last + max(-p[P_STEP], min(p[P_STEP], v - last))


def supervisor_parameters(geom, config: "SafetyConfig", period: float) -> list:
    """The rules' numbers (entries P_*): limits, times, nut travel, retract pose, the causes'
    mask, and the geometry and constants of the forward kinematics (``kinematics.forward``)."""
    lo, hi = (list(v) for v in nut_travel(geom, margin=0.0))
    retract = list(kinematics.inverse(geom, geom.x1_min, 0.0))
    return [config.force_limit, config.ir_obstacle, period, config.clear_time, config.return_time,
            config.max_nut_speed * period, *lo, *hi, *retract, float(int(STATION_CAUSES)),
            geom.b, geom.l, geom.d, 1e-13, 2.0]


class SafetySupervisor(LeafSystem):
    """State [mode, reason, clear_timer, return_progress, q_safe (2), q_hold (2)]; the rules are
    ``supervisor_causes``, ``supervisor_mode`` and ``limit_command``."""

    def __init__(self, geom, config: SafetyConfig, period: float, initial_position):
        super().__init__()
        self._geom = geom
        self.parameters = supervisor_parameters(geom, config, period)
        self._inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in (
            ("controller_command", 2), ("position_measured", 2), ("force_measured", 2), ("ir", 4),
            ("station_status", 1), ("operator_on", 1))}
        self._ports = tuple(self._inputs.values())   # in the order above; Update reads only what it needs
        q0 = list(initial_position)
        self._state = self.DeclareDiscreteState(np.array([RUN, 0.0, 0.0, 0.0] + q0 + q0))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareStateOutputPort("state", self._state)

    def causes(self, force, ir, station_status, operator_on) -> int:
        """``supervisor_causes`` of one sample."""
        return supervisor_causes(force, ir, station_status, operator_on, self.parameters)

    def blocked(self, ir, q_now, q_hold) -> bool:
        """``obstacle_on_way_back`` from the held and the present nut positions; True where either
        gives no pose of the unit."""
        try:
            h_hold = kinematics.ends_from_nuts(self._geom, *q_hold)
            h_now = kinematics.ends_from_nuts(self._geom, *q_now)
        except ValueError:
            return True
        return obstacle_on_way_back(ir, *h_hold, *h_now, self.parameters)

    def Update(self, context, state):
        x = context.get_discrete_state(self._state).get_value().tolist()
        command, position, force, ir, station_status, operator_on = self._ports
        ir = ir.Eval(context).tolist()
        p = self.parameters
        now = supervisor_causes(force.Eval(context).tolist(), ir, station_status.Eval(context)[0],
                                operator_on.Eval(context)[0], p)
        blocked = x[0] == RETRACT and not now and self.blocked(ir, position.Eval(context).tolist(), x[6:8])
        out = [0.0] * 8
        if supervisor_mode(x, now, blocked, p, out):
            out[4], out[5] = command.Eval(context).tolist()
        limit_command(x, p, out)
        state.get_mutable_vector(self._state).SetFromVector(out)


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
