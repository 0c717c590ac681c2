"""``make_controller``: the force controller sub-diagram for both sides (Fig. 4.9, 4.20, 4.24).

Inputs ``force_reference`` (2, N), ``load_cell.force_measured`` (2, N),
``ball_screw.position_measured`` (2, m); output ``ball_screw.position_command`` (2, m), so that
``builder.Connect`` by name wires it to any station. Also exported for logging:
``controller.status``, ``impedance.force_error``, ``impedance.x_dc``, ``impedance.stiffness``
(K(t) of Eq. 4.4), and ``dob.estimate`` / ``smc.sliding`` in the modes that have them.

Signal flow (positions toward the wall, relative to the pose where the controller started):
force input -> E -> FTIC -> u [+ SMC] (``control_law``) -> u_t = u - d_hat -> position stage
(limits, IK: ``position_target``, ``position_output``) -> q_cmd, with d_hat = sat(Q Pn^-1 f -
Q z^-n u_t) in the DOB modes (``dob_estimator``, ``dob_estimate``). The position stage's shortfall
(requested minus applied) holds FTIC's and the SMC's integrators while a limit holds (anti-windup).

Gains are checked before anything is built: Lambda(s) of (4.14) must be Hurwitz at
``check_stiffness`` *and* the loop closed around Pn must be stable (``loops.check_loop``);
either failure is refused unless ``allow_unstable_gains``. In the DOB modes a cut-off that the
whole-loop small-gain test (4.46) does not certify raises one ``RobustnessWarning`` (the test is
only sufficient, so this warns and does not refuse).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Literal, Optional

import numpy as np
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    Saturation,
    SymbolicVectorSystem,
    ZeroOrderHold,
)

from ..config import ConfigError, load_dataclass
from ..expressions import symbolic_arithmetic
from ..model.gains import PRESETS, ImpedanceGains
from ..model.loops import check_gains, check_loop, robustness_at
from ..model.units import CONTACT_STIFFNESS
from ..physics.kinematics import Geometry
from .brush_schedule import BrushStage, apply_stage, check_schedule, stage_for
from .dob import DobConfig, dob_estimator_system
from .impedance import FTIC_ROWS, adaptive_stiffness_system, ftic_law
from .signals import (
    FORCE_STATE,
    POSE_ROWS,
    POSITION_STATE,
    OperatingPoint,
    force_input_law,
    inverse_kinematics_law,
    position_output_law,
    position_pose_law,
)
from .smc import SMC_OUTPUTS, SMC_STATE, SmcConfig, sliding_mode_law

MODES = ("ftic", "ftic+dob", "ftic+dob+smc")


class RobustnessWarning(UserWarning):
    """The DOB's cut-off is not certified by the whole-loop small-gain test (4.46)."""


_WARNED = set()


def check_controller(config: "ControllerConfig") -> dict:
    """The verdicts ``make_controller`` acts on: Lambda(s) (4.14), the loop with Pn, and in the DOB
    modes ||W2 T'||_inf away from DC at the configured cut-off (Eq. 4.46), for the brush stage in
    force (``ControllerConfig.scheduled``)."""
    config = config.scheduled()
    gains = config.impedance_gains()
    out = {"lambda": check_gains(gains, config.check_stiffness), "loop": check_loop(gains)}
    if config.mode != "ftic":
        out["robust"] = robustness_at(gains, config.dob)
    return out


@dataclasses.dataclass
class ControllerConfig:
    """What ``make_controller`` builds.

    gains: a preset name (``thesis-sim`` = Ch. 5.2, ``thesis-tuned`` = Sec. 4.1.3,
    ``thesis-initial``), a YAML file of SI gains, or a mapping of them.
    check_stiffness: the contact stiffness (N/m) at which the impedance loop must pass the exact
    Hurwitz test of Lambda(s), Eq. (4.14); ``allow_unstable_gains`` overrides the refusal.
    brush_schedule: stages of other DOB and SMC settings above a brush speed (``brush_schedule``);
    the one in force at ``brush_rpm`` is built (none known: the design's own, ``dob`` and ``smc``).
    """

    mode: Literal["ftic", "ftic+dob", "ftic+dob+smc"] = "ftic+dob+smc"
    gains: object = "thesis-sim"
    control_period: float = 1e-3
    force_ramp_rate: float = 20.0      # N/s, how fast the reference moves to a new value
    max_nut_speed: float = 0.2         # m/s
    dob: DobConfig = dataclasses.field(default_factory=DobConfig)
    smc: SmcConfig = dataclasses.field(default_factory=SmcConfig)
    brush_schedule: list[BrushStage] = dataclasses.field(default_factory=list)
    brush_rpm: Optional[float] = None  # the brush's commanded speed: picks the stage in force
    geometry: Optional[str] = None
    hold_input: bool = False           # export ``controller.hold`` (for the safety supervisor)
    check_stiffness: float = CONTACT_STIFFNESS
    allow_unstable_gains: bool = False

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"controller mode must be one of {list(MODES)}, got {self.mode!r}")
        if not (isinstance(self.gains, str) and self.gains in PRESETS):   # a preset keeps its name
            self.gains = ImpedanceGains.load(self.gains)
        if not (0 < self.control_period <= 0.1 and self.force_ramp_rate > 0 and self.max_nut_speed > 0):
            raise ConfigError(f"controller: control_period in (0, 0.1], force_ramp_rate > 0, max_nut_speed > 0: {self}")
        self.brush_schedule = [s if isinstance(s, BrushStage) else load_dataclass(BrushStage, s, "brush_schedule")
                               for s in self.brush_schedule]
        check_schedule(self.brush_schedule)
        for i, stage in enumerate(self.brush_schedule):   # refuse a bad stage now, not when a brush picks it
            apply_stage(self.dob, self.smc, stage, f"brush_schedule[{i}]")
        if self.brush_rpm is not None and not (math.isfinite(self.brush_rpm) and self.brush_rpm >= 0):
            raise ConfigError(f"controller.brush_rpm must be a speed >= 0 (rpm), got {self.brush_rpm!r}")

    def scheduled(self) -> "ControllerConfig":
        """This design with the stage in force at ``brush_rpm`` applied (and no schedule left)."""
        if not self.brush_schedule:
            return self
        stage = stage_for(self.brush_schedule, self.brush_rpm or 0.0)
        dob, smc = apply_stage(self.dob, self.smc, stage)
        return dataclasses.replace(self, dob=dob, smc=smc, brush_schedule=[])

    @staticmethod
    def from_yaml(path_or_text) -> "ControllerConfig":
        return load_dataclass(ControllerConfig, path_or_text, "controller")

    def impedance_gains(self) -> ImpedanceGains:
        return ImpedanceGains.load(self.gains)


def _check_or_refuse(config: "ControllerConfig", gains: ImpedanceGains):
    """Refuse gains that fail Lambda(s) (4.14) or the loop with Pn (unless allowed); warn once per
    gain set and cut-off that the whole-loop small-gain test (4.46) does not certify."""
    verdict = check_controller(config)
    if not config.allow_unstable_gains:
        lam, loop = verdict["lambda"], verdict["loop"]
        if not lam["stable"]:
            raise ValueError(
                f"impedance gains {gains.in_thesis_units()} make Lambda(s) of Eq. (4.14) unstable at "
                f"ke = {config.check_stiffness} N/m (roots {np.round(lam['roots'], 3)}); "
                "set allow_unstable_gains: true to run them anyway")
        if not loop["stable"]:
            m = loop["margins"]
            raise ValueError(
                f"impedance gains {gains.in_thesis_units()} pass Lambda(s) of (4.14) but the loop closed around "
                f"the plant Pn (4.23) is unstable: poles with Re > 0 {np.round(loop['poles'][loop['poles'].real > 0], 3)}, "
                f"zeta = {loop['zeta']:.2f}, gain margin {m['gain_margin']:.3g}, phase margin "
                f"{m['phase_margin_deg']:.1f} deg; set allow_unstable_gains: true to run them anyway")
    robust = verdict.get("robust")
    key = (gains, config.dob.cutoff_hz, config.dob.kind)
    if robust is not None and not robust["WT_stable"] and key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(
            f"DOB cut-off {config.dob.cutoff_hz} Hz ({config.dob.kind}) is not certified by the whole-loop "
            f"small-gain test (4.46): ||W2 T'||_inf = {robust['WT_away']:.2f} >= 1 with gains "
            f"{gains.in_thesis_units()}; `ropeclean analyse` gives the largest certified cut-off",
            RobustnessWarning, stacklevel=3)


LAW_OUTPUTS = ("dh_ctrl", "error", "int_error", "x_dc")


def control_law_system(config: "ControllerConfig", gains: ImpedanceGains):
    """``control_law`` as one stateless C++ ``SymbolicVectorSystem``, and its state's layout."""
    inputs, outputs, layout = control_law(config, gains)
    return SymbolicVectorSystem(input=inputs, output=outputs), layout


def control_law(config: "ControllerConfig", gains: ImpedanceGains):
    """Force input (``signals.force_input_law``), FTIC (``impedance.ftic_law``) and, in the SMC mode,
    the SMC (``smc.sliding_mode_law``) as one stateless C++ system evaluated once a step, and the size
    of its state (``_add_discrete_law`` holds it). Input [force_reference (2), force_measured (2),
    hold (1), operating point force (4), the position stage's shortfall (2), own state]; output
    [next state, the rows of ``LAW_OUTPUTS`` (2 each)]. Returns the input variables, the output
    expressions and the state's layout, {stage: slice}:
    ``force`` (rows of ``FORCE_STATE``), ``ftic`` (6) and, with the SMC, ``smc`` (``SMC_STATE`` per side)."""
    T = config.control_period
    smc = config.mode == "ftic+dob+smc"
    u = MakeVectorVariable(2 + 2 + 1 + 4 + 2, "u")
    target, measured, hold, f0, target0, shortfall = u[0:2], u[2:4], u[4], u[5:7], u[7:9], u[9:11]
    xf, xi = MakeVectorVariable(9, "force"), MakeVectorVariable(6, "ftic")
    xs = MakeVectorVariable(10, "smc") if smc else []
    with symbolic_arithmetic():   # numpy on arrays of expressions (``expressions.symbolic_arithmetic``)
        force_next, force = force_input_law(xf, target, measured, hold, f0, target0, T, config.force_ramp_rate)
        ftic_next, ftic = ftic_law(xi, force["error"], shortfall, gains, T)
        dh = ftic[FTIC_ROWS["dh"]]
        state, dynamics = list(xf) + list(xi), list(force_next) + list(ftic_next)
        if smc:
            smc_next, smc_out = sliding_mode_law(xs, force["error"], shortfall, config.smc, gains, T)
            dh = dh + smc_out[SMC_OUTPUTS["position"]]
            state, dynamics = state + list(xs), dynamics + list(smc_next)
    outputs = list(dh) + force["error"] + list(ftic[FTIC_ROWS["int_error"]]) + list(ftic[FTIC_ROWS["x_dc"]])
    layout = {"force": slice(0, 9), "ftic": slice(9, 15)}
    if smc:
        layout["smc"] = slice(15, 15 + len(xs))
    return list(u) + state, dynamics + outputs, layout


def position_systems(config: "ControllerConfig", geom, with_dob: bool):
    """``position_laws`` as three stateless C++ ``SymbolicVectorSystem``s."""
    return tuple(SymbolicVectorSystem(input=inputs, output=outputs)
                 for inputs, outputs in position_laws(config, geom, with_dob))


def position_laws(config: "ControllerConfig", geom, with_dob: bool):
    """The position stage (``signals``) as three laws (input variables, output expressions): the
    clamped pose, input [dh (2), (DOB
    estimate d_hat (2),) operating point pose (4)]; the inverse kinematics of that pose; both
    stateless; and the next state (speed limit, fault hold, the supervisor's hold), input
    [``TARGET_ROWS`` (7), q_measured (2), hold (1), fault (1), q0 (2), operating point pose (4), own
    state (9)]."""
    dh = MakeVectorVariable(2, "dh")
    d_hat = MakeVectorVariable(2, "d_hat") if with_dob else []
    pose = MakeVectorVariable(4, "pose")
    correction = [dh[i] - d_hat[i] for i in range(2)] if with_dob else list(dh)
    clamped_pose = (list(dh) + list(d_hat) + list(pose), position_pose_law(correction, pose[2:4], geom))
    rows = MakeVectorVariable(max(r.stop for r in POSE_ROWS.values()), "pose_rows")
    target = (list(rows), inverse_kinematics_law(rows, geom))
    u = MakeVectorVariable(7 + 2 + 1 + 1 + 2 + 4, "u")
    x = MakeVectorVariable(9, "position")
    update = position_output_law(x, u[0:7], u[7:9], u[9], u[10], u[11:13], u[13:15], u[15:17], geom,
                                 config.control_period, config.max_nut_speed)
    return clamped_pose, target, (list(u) + list(x), update)


def _add_discrete_law(builder, name: str, law, input_sizes, n_state: int, period: float):
    """Wire a stateless ``law`` (input [inputs, x], output [x_next, y]) with a ``ZeroOrderHold``
    holding x: x_{k+1} = f(x_k, u_k) and y_k = g(x_k, u_k) from one evaluation a step, and readers of
    the state (logs included) read the hold, never re-evaluating the law. The state starts at zero.
    Returns (input multiplexer, state port, y port or None)."""
    system = builder.AddNamedSystem(name, law)
    mux = builder.AddNamedSystem(f"{name}_input", Multiplexer(list(input_sizes) + [n_state]))
    builder.Connect(mux.get_output_port(), system.get_input_port())
    hold = builder.AddNamedSystem(f"{name}_state", ZeroOrderHold(period, n_state))
    builder.Connect(hold.get_output_port(), mux.get_input_port(len(input_sizes)))
    n_out = law.get_output_port().size() - n_state
    if n_out == 0:
        builder.Connect(system.get_output_port(), hold.get_input_port())
        return mux, hold.get_output_port(), None
    split = builder.AddNamedSystem(f"{name}_output", Demultiplexer([n_state, n_out]))
    builder.Connect(system.get_output_port(), split.get_input_port())
    builder.Connect(split.get_output_port(0), hold.get_input_port())
    return mux, hold.get_output_port(), split.get_output_port(1)


def _split(builder, name, port, sizes: dict) -> dict:
    """{row name: port} of a Demultiplexer splitting ``port`` into ``sizes`` (in order)."""
    demux = builder.AddNamedSystem(name, Demultiplexer(list(sizes.values())))
    builder.Connect(port, demux.get_input_port())
    return {row: demux.get_output_port(i) for i, row in enumerate(sizes)}


def make_controller(config: ControllerConfig | None = None):
    """Build the controller Diagram for ``config`` (refuses gains that fail the Hurwitz test).

    Every system that runs at the control rate evaluates in C++: ``control_law`` (force input,
    FTIC, SMC), ``dob_estimator`` (Q and Q Pn^-1), ``position_pose``, ``position_target`` and
    ``position_output``; the operating point is latched once, at initialisation
    (``signals.OperatingPoint``)."""
    config = config or ControllerConfig()
    if not isinstance(config, ControllerConfig):
        config = ControllerConfig.from_yaml(config)
    config = config.scheduled()
    gains = config.impedance_gains()
    _check_or_refuse(config, gains)
    geom = Geometry.from_yaml(config.geometry) if config.geometry else Geometry.default()
    with_dob = config.mode != "ftic"
    builder = DiagramBuilder()

    T = config.control_period
    op = builder.AddNamedSystem("operating_point", OperatingPoint(geom))
    law, layout = control_law_system(config, gains)
    n_law = max(rows.stop for rows in layout.values())
    law_in, law_state, law_y = _add_discrete_law(builder, "control_law", law, [2, 2, 1, 4, 2], n_law, T)
    law_port = _split(builder, "control_law_rows", law_y, {name: 2 for name in LAW_OUTPUTS})
    state_port = _split(builder, "control_law_state_rows", law_state, dict(
        [(name, rows.stop - rows.start) for name, rows in FORCE_STATE.items()] + [("impedance", n_law - 9)]))
    law_port.update({name: state_port[name] for name in ("force", "error_rate", "fault")})

    clamped_pose, target, position = position_systems(config, geom, with_dob)
    clamped_pose = builder.AddNamedSystem("position_pose", clamped_pose)
    target = builder.AddNamedSystem("position_target", target)
    target_in = builder.AddNamedSystem("position_pose_input", Multiplexer([2, 2, 4] if with_dob else [2, 4]))
    builder.Connect(target_in.get_output_port(), clamped_pose.get_input_port())
    builder.Connect(clamped_pose.get_output_port(), target.get_input_port())
    pos_in, pos_state, _ = _add_discrete_law(builder, "position_output", position, [7, 2, 1, 1, 2, 4], 9, T)
    pos_port = _split(builder, "position_output_rows", pos_state,
                      {name: rows.stop - rows.start for name, rows in POSITION_STATE.items()})

    # inputs, fanned out to the operating point and the stages
    for name, port, stages in (("force_reference", "force_reference", [law_in.get_input_port(0)]),
                               ("load_cell.force_measured", "force_measured", [law_in.get_input_port(1)]),
                               ("ball_screw.position_measured", "position_measured", [pos_in.get_input_port(1)])):
        index = builder.ExportInput(op.GetInputPort(port), name)
        for stage in stages:
            builder.ConnectInput(index, stage)
    if config.hold_input:
        index = builder.ExportInput(law_in.get_input_port(2), "controller.hold")
        builder.ConnectInput(index, pos_in.get_input_port(2))
    else:
        never = builder.AddNamedSystem("never_held", ConstantVectorSource([0.0])).get_output_port()
        builder.Connect(never, law_in.get_input_port(2))
        builder.Connect(never, pos_in.get_input_port(2))
    builder.Connect(op.GetOutputPort("force"), law_in.get_input_port(3))
    builder.Connect(pos_port["shortfall"], law_in.get_input_port(4))
    builder.Connect(law_port["dh_ctrl"], target_in.get_input_port(0))
    builder.Connect(op.GetOutputPort("pose"), target_in.get_input_port(target_in.num_input_ports() - 1))
    builder.Connect(target.get_output_port(), pos_in.get_input_port(0))
    builder.Connect(law_port["fault"], pos_in.get_input_port(3))
    builder.Connect(op.GetOutputPort("nuts"), pos_in.get_input_port(4))
    builder.Connect(op.GetOutputPort("pose"), pos_in.get_input_port(5))

    if with_dob:   # the Q filter sees the plant input actually applied (anti-windup)
        dob = builder.AddNamedSystem("dob_estimator", dob_estimator_system(config.dob, config.control_period))
        dob_in = builder.AddNamedSystem("dob_estimator_input", Multiplexer([2, 2]))
        builder.Connect(law_port["force"], dob_in.get_input_port(0))
        builder.Connect(pos_port["applied_correction"], dob_in.get_input_port(1))
        builder.Connect(dob_in.get_output_port(), dob.get_input_port())
        bound = config.dob.max_estimate
        d_hat = builder.AddNamedSystem("dob_estimate", Saturation(np.full(2, -bound), np.full(2, bound)))
        builder.Connect(dob.get_output_port(), d_hat.get_input_port())
        builder.Connect(d_hat.get_output_port(), target_in.get_input_port(1))
        builder.ExportOutput(d_hat.get_output_port(), "dob.estimate")
    if "smc" in layout:   # the sliding value s of each side, from the SMC's state
        rows = np.zeros((2, n_law))
        for side in range(2):
            rows[side, layout["smc"].start + len(SMC_STATE) * side + SMC_STATE.index("s")] = 1.0
        sliding = builder.AddNamedSystem("smc_sliding", MatrixGain(rows))
        builder.Connect(law_state, sliding.get_input_port())
        builder.ExportOutput(sliding.get_output_port(), "smc.sliding")

    command = builder.AddNamedSystem("position_command", Adder(2, 2))
    builder.Connect(op.GetOutputPort("nuts"), command.get_input_port(0))
    builder.Connect(pos_port["position_command"], command.get_input_port(1))
    builder.ExportOutput(command.get_output_port(), "ball_screw.position_command")
    builder.ExportOutput(pos_port["status"], "controller.status")
    builder.ExportOutput(pos_port["applied_correction"], "controller.applied_correction")
    builder.ExportOutput(law_port["force"], "controller.force_change")
    # Logs: E_f, x_dc and K(t) (evaluated only when read).
    builder.ExportOutput(law_port["error"], "impedance.force_error")
    builder.ExportOutput(law_port["x_dc"], "impedance.x_dc")
    stiffness_in = builder.AddNamedSystem("stiffness_input", Multiplexer([2, 2, 2, 2]))
    for i, name in enumerate(("error", "error_rate", "int_error", "x_dc")):
        builder.Connect(law_port[name], stiffness_in.get_input_port(i))
    stiffness = builder.AddNamedSystem("adaptive_stiffness", adaptive_stiffness_system(gains))
    builder.Connect(stiffness_in.get_output_port(), stiffness.get_input_port())
    builder.ExportOutput(stiffness.get_output_port(), "impedance.stiffness")
    diagram = builder.Build()
    diagram.set_name(f"controller_{config.mode}")
    return diagram
