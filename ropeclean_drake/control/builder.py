"""``make_controller``: the force controller sub-diagram for both sides (Fig. 4.9, 4.20, 4.24).

Inputs ``force_reference`` (2, N), ``load_cell.force_measured`` (2, N),
``ball_screw.position_measured`` (2, m); output ``ball_screw.position_command`` (2, m), so that
``builder.Connect`` by name wires it to any station. Also exported for logging:
``controller.status``, ``impedance.force_error``, ``impedance.x_dc``, ``impedance.stiffness``
(K(t) of Eq. 4.4), and ``dob.estimate`` / ``smc.sliding`` in the modes that have them.

Signal flow (positions toward the wall, relative to the pose where the controller started):
ForceInput -> E -> FTIC -> u [+ SMC] -> u_t = u - d_hat -> PositionOutput (limits, IK) -> q_cmd,
with d_hat = sat(Q Pn^-1 f - Q z^-n u_t) in the DOB modes. PositionOutput's shortfall (requested
minus applied) holds FTIC's and the SMC's integrators while a limit holds (anti-windup).

Gains are checked before anything is built: Lambda(s) of (4.14) must be Hurwitz at
``check_stiffness`` *and* the loop closed around Pn must be stable (``loops.check_loop``);
either failure is refused unless ``allow_unstable_gains``. In the DOB modes a cut-off that the
whole-loop small-gain test (4.46) does not certify raises one ``RobustnessWarning`` (the test is
only sufficient, so this warns and does not refuse).
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Literal, Optional

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantVectorSource, Gain, MatrixGain, Multiplexer, PassThrough,
                                        Saturation)

from ..analysis.loops import check_gains, check_loop, robust_stability
from ..config import ConfigError, load_dataclass
from ..kinematics import Geometry
from .dob import DobConfig, dob_filters
from .gains import PRESETS, ImpedanceGains
from .impedance import AdaptiveStiffness, ftic_with_anti_windup
from .signals import FORCE_STATE, POSITION_STATE, ForceInput, PositionOutput
from .smc import SMC_OUTPUTS, SmcConfig, sliding_mode_system

MODES = ("ftic", "ftic+dob", "ftic+dob+smc")


class RobustnessWarning(UserWarning):
    """The DOB's cut-off is not certified by the whole-loop small-gain test (4.46)."""


_WARNED = set()


def check_controller(config: "ControllerConfig") -> dict:
    """The verdicts ``make_controller`` acts on: Lambda(s) (4.14), the loop with Pn, and in the DOB
    modes ||W2 T'||_inf away from DC at the configured cut-off (Eq. 4.46)."""
    gains = config.impedance_gains()
    out = {"lambda": check_gains(gains, config.check_stiffness), "loop": check_loop(gains)}
    if config.mode != "ftic":
        out["robust"] = robust_stability([config.dob.cutoff_hz], gains, config.dob.kind)[0]
    return out


@dataclasses.dataclass
class ControllerConfig:
    """What ``make_controller`` builds.

    gains: a preset name (``thesis-sim`` = Ch. 5.2, ``thesis-tuned`` = Sec. 4.1.3,
    ``thesis-initial``), a YAML file of SI gains, or a mapping of them.
    check_stiffness: the contact stiffness (N/m) at which the impedance loop must pass the exact
    Hurwitz test of Lambda(s), Eq. (4.14); ``allow_unstable_gains`` overrides the refusal.
    """

    mode: Literal["ftic", "ftic+dob", "ftic+dob+smc"] = "ftic+dob+smc"
    gains: object = "thesis-sim"
    control_period: float = 1e-3
    force_ramp_rate: float = 20.0      # N/s, how fast the reference moves to a new value
    max_nut_speed: float = 0.2         # m/s
    dob: DobConfig = dataclasses.field(default_factory=DobConfig)
    smc: SmcConfig = dataclasses.field(default_factory=SmcConfig)
    geometry: Optional[str] = None
    hold_input: bool = False           # export ``controller.hold`` (for the safety supervisor)
    check_stiffness: float = 2290.0
    allow_unstable_gains: bool = False

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"controller mode must be one of {list(MODES)}, got {self.mode!r}")
        if isinstance(self.gains, dict):
            self.gains = load_dataclass(ImpedanceGains, self.gains, "controller.gains")
        elif isinstance(self.gains, str) and self.gains.endswith((".yaml", ".yml")):
            self.gains = ImpedanceGains.from_file(self.gains)
        elif isinstance(self.gains, str) and self.gains not in PRESETS and not self.gains.endswith((".yaml", ".yml")):
            raise ConfigError(f"unknown gain preset {self.gains!r}; presets are {sorted(PRESETS)}")
        elif not isinstance(self.gains, (str, ImpedanceGains)):
            raise ConfigError(f"controller.gains: a preset name {sorted(PRESETS)}, a YAML file or a mapping of "
                              f"gains, got {self.gains!r}")
        if not (0 < self.control_period <= 0.1 and self.force_ramp_rate > 0 and self.max_nut_speed > 0):
            raise ConfigError(f"controller: control_period in (0, 0.1], force_ramp_rate > 0, max_nut_speed > 0: {self}")

    @staticmethod
    def from_yaml(path_or_text) -> "ControllerConfig":
        return load_dataclass(ControllerConfig, path_or_text, "controller")

    def impedance_gains(self) -> ImpedanceGains:
        return ImpedanceGains.load(self.gains)


def _select(rows, total):
    if isinstance(rows, slice):
        rows = list(range(total))[rows]
    m = np.zeros((len(rows), total))
    for r, i in enumerate(rows):
        m[r, i] = 1.0
    return MatrixGain(m)


def make_controller(config: ControllerConfig | None = None):
    """Build the controller Diagram for ``config`` (refuses gains that fail the Hurwitz test)."""
    config = config or ControllerConfig()
    if not isinstance(config, ControllerConfig):
        config = ControllerConfig.from_yaml(config)
    gains = config.impedance_gains()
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
            RobustnessWarning, stacklevel=2)
    geom = Geometry.from_yaml(config.geometry) if config.geometry else Geometry.default()
    T = config.control_period
    builder = DiagramBuilder()

    force_in = builder.AddNamedSystem("force_input", ForceInput(T, config.force_ramp_rate))
    builder.ExportInput(force_in.get_input_port(0), "force_reference")
    builder.ExportInput(force_in.get_input_port(1), "load_cell.force_measured")
    n_force = FORCE_STATE["fault"].stop
    error = builder.AddNamedSystem("force_error", _select(FORCE_STATE["error"], n_force))
    builder.Connect(force_in.get_output_port(0), error.get_input_port())
    fault = builder.AddNamedSystem("force_fault", _select(FORCE_STATE["fault"], n_force))
    builder.Connect(force_in.get_output_port(0), fault.get_input_port())

    output = builder.AddNamedSystem("position_output", PositionOutput(geom, T, config.max_nut_speed))
    n_pos = POSITION_STATE["status"].stop
    shortfall = builder.AddNamedSystem("output_shortfall", _select(POSITION_STATE["shortfall"], n_pos))
    builder.Connect(output.get_output_port(0), shortfall.get_input_port())

    # [E_f, shortfall]: the input of FTIC and the SMC, both of which hold their state on it.
    error_and_shortfall = builder.AddNamedSystem("error_and_shortfall", Multiplexer([2, 2]))
    builder.Connect(error.get_output_port(), error_and_shortfall.get_input_port(0))
    builder.Connect(shortfall.get_output_port(), error_and_shortfall.get_input_port(1))

    f_change = builder.AddNamedSystem("force_change", _select(FORCE_STATE["force_change"], n_force))
    builder.Connect(force_in.get_output_port(0), f_change.get_input_port())
    ftic = builder.AddNamedSystem("ftic", ftic_with_anti_windup(gains, T))
    builder.Connect(error_and_shortfall.get_output_port(), ftic.get_input_port())
    ftic_dh = builder.AddNamedSystem("ftic_position", _select([0, 1], 6))
    builder.Connect(ftic.get_output_port(), ftic_dh.get_input_port())
    u = ftic_dh.get_output_port()

    if config.mode == "ftic+dob+smc":
        smc = builder.AddNamedSystem("smc", sliding_mode_system(config.smc, gains, T))
        builder.Connect(error_and_shortfall.get_output_port(), smc.get_input_port())
        smc_out = {}
        for name in ("position", "sliding"):
            smc_out[name] = builder.AddNamedSystem(f"smc_{name}", _select(SMC_OUTPUTS[name], 4))
            builder.Connect(smc.get_output_port(), smc_out[name].get_input_port())
        total = builder.AddNamedSystem("ftic_plus_smc", Adder(2, 2))
        builder.Connect(u, total.get_input_port(0))
        builder.Connect(smc_out["position"].get_output_port(), total.get_input_port(1))
        u = total.get_output_port()
        builder.ExportOutput(smc_out["sliding"].get_output_port(), "smc.sliding")

    if config.mode in ("ftic+dob", "ftic+dob+smc"):
        Q, Q_pn_inv = dob_filters(config.dob, T)
        Q = builder.AddNamedSystem("dob_Q", Q)
        Q_pn_inv = builder.AddNamedSystem("dob_Q_Pn_inv", Q_pn_inv)
        builder.Connect(f_change.get_output_port(), Q_pn_inv.get_input_port())
        diff = builder.AddNamedSystem("dob_difference", Adder(2, 2))
        neg_q = builder.AddNamedSystem("dob_minus_Q", Gain(-1.0, 2))
        builder.Connect(Q_pn_inv.get_output_port(), diff.get_input_port(0))
        builder.Connect(Q.get_output_port(), neg_q.get_input_port())
        builder.Connect(neg_q.get_output_port(), diff.get_input_port(1))
        bound = config.dob.max_estimate
        d_hat = builder.AddNamedSystem("dob_estimate", Saturation(np.full(2, -bound), np.full(2, bound)))
        builder.Connect(diff.get_output_port(), d_hat.get_input_port())
        minus = builder.AddNamedSystem("dob_minus_estimate", Gain(-1.0, 2))
        builder.Connect(d_hat.get_output_port(), minus.get_input_port())
        u_t = builder.AddNamedSystem("dob_compensated", Adder(2, 2))
        builder.Connect(u, u_t.get_input_port(0))
        builder.Connect(minus.get_output_port(), u_t.get_input_port(1))
        u = u_t.get_output_port()
        builder.ExportOutput(d_hat.get_output_port(), "dob.estimate")

    builder.Connect(u, output.get_input_port(0))
    builder.Connect(fault.get_output_port(), output.get_input_port(2))
    builder.ExportInput(output.get_input_port(1), "ball_screw.position_measured")
    if config.hold_input:
        hold = builder.AddNamedSystem("hold", PassThrough(1))
        builder.ExportInput(hold.get_input_port(), "controller.hold")
        hold = hold.get_output_port()
    else:
        hold = builder.AddNamedSystem("never_held", ConstantVectorSource([0.0])).get_output_port()
    builder.Connect(hold, force_in.GetInputPort("hold"))
    builder.Connect(hold, output.GetInputPort("hold"))
    picks = {}
    for name in ("position_command", "status", "applied_correction"):
        picks[name] = builder.AddNamedSystem(f"output_{name}", _select(POSITION_STATE[name], n_pos))
        builder.Connect(output.get_output_port(0), picks[name].get_input_port())
    if config.mode != "ftic":   # the DOB's Q sees the plant input actually applied (anti-windup)
        builder.Connect(picks["applied_correction"].get_output_port(), Q.get_input_port())
    builder.ExportOutput(picks["position_command"].get_output_port(), "ball_screw.position_command")
    builder.ExportOutput(picks["status"].get_output_port(), "controller.status")
    builder.ExportOutput(picks["applied_correction"].get_output_port(), "controller.applied_correction")
    builder.ExportOutput(f_change.get_output_port(), "controller.force_change")

    # Logs: E_f, x_dc and K(t).
    builder.ExportOutput(error.get_output_port(), "impedance.force_error")
    x_dc = builder.AddNamedSystem("x_dc", _select([2, 3], 6))
    builder.Connect(ftic.get_output_port(), x_dc.get_input_port())
    builder.ExportOutput(x_dc.get_output_port(), "impedance.x_dc")
    rate = builder.AddNamedSystem("force_error_rate", _select(FORCE_STATE["error_rate"], n_force))
    builder.Connect(force_in.get_output_port(0), rate.get_input_port())
    integral = builder.AddNamedSystem("int_error", _select([4, 5], 6))
    builder.Connect(ftic.get_output_port(), integral.get_input_port())
    mux = builder.AddNamedSystem("stiffness_input", Multiplexer([2, 2, 2, 2]))
    for i, port in enumerate((error.get_output_port(), rate.get_output_port(), integral.get_output_port(),
                              x_dc.get_output_port())):
        builder.Connect(port, mux.get_input_port(i))
    stiffness = builder.AddNamedSystem("adaptive_stiffness", AdaptiveStiffness(gains))
    builder.Connect(mux.get_output_port(), stiffness.get_input_port(0))
    builder.ExportOutput(stiffness.get_output_port(0), "impedance.stiffness")
    diagram = builder.Build()
    diagram.set_name(f"controller_{config.mode}")
    return diagram
