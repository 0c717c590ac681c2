"""Controllers of Sec. 4.1-4.2 against their transfer functions and the thesis's qualitative claims."""

import math

import control
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, LinearSystem, LogVectorOutput

from ropeclean_drake.physics import kinematics as k
from ropeclean_drake.model import loops
from ropeclean_drake.config import ConfigError
from ropeclean_drake.control import ControllerConfig, DobConfig, ImpedanceGains, PRESETS, make_controller
from ropeclean_drake.control.dob import dob_filters
from ropeclean_drake.control.impedance import ftic_system
from ropeclean_drake.scenarios import run_scenario
from ropeclean_drake.station import Status


def discrete_response(system: LinearSystem, period, freqs_hz, row, col):
    A, B, C, D = system.A(), system.B(), system.C(), system.D()
    out = []
    for f in freqs_hz:
        z = np.exp(2j * math.pi * f * period)
        out.append((C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[row, col])
    return np.array(out)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_ftic_is_the_discretised_impedance_controller(preset):
    """E_f -> dh of the FTIC system equals -C(s) of Eq. (4.39) within 1 % up to 10 Hz."""
    gains = PRESETS[preset]
    freqs = np.logspace(-2, 1, 25)
    sys_ = ftic_system(gains, 1e-3)
    ours = discrete_response(sys_, 1e-3, freqs, 0, 0)
    theory = -np.array([complex(loops.impedance_controller(gains)(2j * math.pi * f)) for f in freqs])
    assert np.max(np.abs(ours / theory - 1)) < 0.01
    assert np.allclose(discrete_response(sys_, 1e-3, freqs, 0, 1), 0)  # the sides are independent


def test_dob_estimation_error_follows_q_minus_one():
    """With P = Pn and a sinusoidal input disturbance d, d_hat - d = (Q - 1) d (Eq. 4.51)."""
    T = 1e-3
    config = DobConfig(cutoff_hz=2.0, delay_steps=0)   # this test's plant answers in the same step
    plant = control.c2d(control.ss(loops.nominal_plant()), T, "zoh")
    for f_dist in (0.5, 2.0):
        builder = DiagramBuilder()
        Qd, QPd = dob_filters(config, T)
        Q = builder.AddSystem(Qd)
        QP = builder.AddSystem(QPd)
        P = builder.AddSystem(LinearSystem(np.kron(np.eye(2), plant.A), np.kron(np.eye(2), plant.B),
                                           np.kron(np.eye(2), plant.C), np.kron(np.eye(2), plant.D), T))
        from pydrake.systems.primitives import Sine
        d = builder.AddSystem(Sine(np.full(2, 1e-3), np.full(2, 2 * math.pi * f_dist), np.zeros(2), 2))
        d_hat = builder.AddSystem(Adder(2, 2))
        neg = builder.AddSystem(Gain(-1.0, 2))
        u_in = builder.AddSystem(Adder(2, 2))
        builder.Connect(QP.get_output_port(), d_hat.get_input_port(0))
        builder.Connect(Q.get_output_port(), neg.get_input_port())
        builder.Connect(neg.get_output_port(), d_hat.get_input_port(1))
        u_t = builder.AddSystem(Gain(-1.0, 2))              # u = 0: u_t = -d_hat
        builder.Connect(d_hat.get_output_port(), u_t.get_input_port())
        builder.Connect(u_t.get_output_port(), Q.get_input_port())
        builder.Connect(u_t.get_output_port(), u_in.get_input_port(0))
        builder.Connect(d.get_output_port(0), u_in.get_input_port(1))
        builder.Connect(u_in.get_output_port(), P.get_input_port())
        builder.Connect(P.get_output_port(), QP.get_input_port())
        log_est = LogVectorOutput(d_hat.get_output_port(), builder, T)
        log_d = LogVectorOutput(d.get_output_port(0), builder, T)
        sim = Simulator(builder.Build())
        sim.AdvanceTo(6.0 + 4 / f_dist)
        from ropeclean_drake.analysis.sysid import lock_in
        est, dist = log_est.FindLog(sim.get_context()), log_d.FindLog(sim.get_context())
        keep = est.sample_times() > 6.0
        ratio = lock_in(est.sample_times()[keep], est.data()[0][keep], f_dist) / \
            lock_in(dist.sample_times()[keep], dist.data()[0][keep], f_dist)
        Q_theory = complex(loops.q_filter(2.0)(2j * math.pi * f_dist))
        assert abs((ratio - 1) - (Q_theory - 1)) < 0.02 * max(abs(Q_theory - 1), 0.05)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["linear", "multibody"])
def test_step_error_vanishes_within_5_s_in_every_mode(plant):
    """After the 30 mm step, |E_f| < 0.5 N within 5 s (Eq. 4.16), with the tuned gains of Sec. 4.1.3.

    (With the Ch. 5.2 set FTIC alone needs ~7 s: Lambda(s) has a root at -0.41 1/s.)"""
    from ropeclean_drake.scenarios import run_scenarios
    jobs = [("sim_step_30mm", mode, plant) for mode in ("ftic", "ftic+dob", "ftic+dob+smc")]
    for r in run_scenarios(jobs, threads=2, controller_overrides={"gains": "thesis-tuned"}):
        mode = r.mode
        assert r.metrics["settling_time"] < 5.0, (mode, r.metrics["settling_time"])
        assert abs(r.metrics["steady_state_error"]) < 0.5
        # no limit hit, no bad sample (the 20 ms wall ramp's damping spike may exceed the load
        # cell's rating on the multibody station: OVERLOAD is allowed here)
        assert not (int(r.status.max()) & (Status.LIMIT | Status.NONFINITE))


def test_thesis_sim_gains_settle_slowly_without_dob():
    roots = loops.check_gains(PRESETS["thesis-sim"], 2290.0)["roots"]
    assert max(roots.real) == pytest.approx(-0.414, abs=0.01)


def test_the_dobs_undershoot_after_a_wall_step_is_its_nominal_loops():
    """A small wall step (0.3 mm over 50 ms) on the linear station, FTIC and FTIC+DOB with the Ch. 5.2
    gains, against F/w = (1 - Q) Pd / (1 + Pn C e^{-s tau}) (``wall_to_force``): the force within 15 %
    rms, its STD over the step's first 1.19 s within 6 %. The DOB undershoots the reference and raises
    that STD by more than 40 % in both, as the nominal loop says (README, "Calibration": the thesis's
    DOB lowers the step's STD 8 %)."""
    import dataclasses
    from ropeclean_drake.analysis.disturbance_response import wall_force_response
    from ropeclean_drake.scenarios import load_scenario
    amplitude, rise = 3e-4, 0.05
    scenario = load_scenario("sim_step_30mm")
    scenario = dataclasses.replace(scenario, duration=4.0, window=(1.0, 4.0),
                                   wall=[dataclasses.replace(c, amplitude=amplitude, rise_time=rise) for c in scenario.wall])
    gains, dob = ImpedanceGains.load(scenario.gains), DobConfig()
    std, undershoot = {}, {}
    for mode, design in (("ftic", None), ("ftic+dob", dob)):
        r = run_scenario(scenario, mode, "linear")
        after = r.t > 1.0
        ours = r.force[:, 0] - r.force[r.t.searchsorted(0.99), 0]
        theory = wall_force_response(gains, r.t, amplitude * np.clip((r.t - 1.0) / rise, 0.0, 1.0), design)
        rms = np.sqrt(np.mean((ours[after] - theory[after]) ** 2) / np.mean(theory[after] ** 2))
        assert rms < 0.15, (mode, rms)
        window = after & (r.t < 2.19)
        assert ours[window].std() == pytest.approx(theory[window].std(), rel=0.06), mode
        std[mode] = (ours[window].std(), theory[window].std())
        undershoot[mode] = (ours[after].min(), theory[after].min())
    assert std["ftic+dob"][0] > 1.4 * std["ftic"][0] and std["ftic+dob"][1] > 1.4 * std["ftic"][1], std
    assert max(undershoot["ftic+dob"]) < -0.25 * 2.29 * amplitude * 1e3, undershoot   # 25 % of the static change
    assert min(undershoot["ftic"]) > -0.1 * 2.29 * amplitude * 1e3, undershoot


@pytest.mark.slow
def test_multibody_modes_rank_as_the_thesis_claims():
    """STD(FTIC) > STD(+DOB) >= STD(+DOB+SMC) on the sines; the DOB cuts >= 60 %; SMC helps on the step.
    Over half a period of the 0.1 Hz sine, three periods of the 0.4 Hz one and 5 s after the step
    (the scenarios run 20, 10 and 10 s in ``compare``), two loops at a time."""
    import dataclasses
    from ropeclean_drake.scenarios import load_scenario, run_scenarios
    lengths = {"sim_sine_0.1hz_30mm": 6.0, "sim_sine_0.4hz_30mm": 8.5, "sim_step_30mm": 6.0}
    jobs = [(dataclasses.replace(load_scenario(name), duration=duration), mode, "multibody")
            for name, duration in lengths.items() for mode in ("ftic", "ftic+dob", "ftic+dob+smc")]
    std = {(r.scenario, r.mode): r.metrics["std"] for r in run_scenarios(jobs, threads=2)}
    for scenario in ("sim_sine_0.1hz_30mm", "sim_sine_0.4hz_30mm"):
        assert std[scenario, "ftic"] > std[scenario, "ftic+dob"] >= std[scenario, "ftic+dob+smc"]
        assert std[scenario, "ftic+dob"] <= 0.4 * std[scenario, "ftic"]
    assert std["sim_step_30mm", "ftic+dob+smc"] < std["sim_step_30mm", "ftic+dob"]


class NanForce(LeafSystem):
    """30 N with a burst of NaN samples in [0.5, 0.6) s."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("f", 2, self.Calc)

    def Calc(self, context, output: BasicVector):
        t = context.get_time()
        output.SetFromVector(np.full(2, np.nan) if 0.5 <= t < 0.6 else np.full(2, 30.0 + 5 * math.sin(3 * t)))


def test_nan_force_holds_the_last_safe_command_and_flags_it(geom):
    q0 = np.array(k.inverse(geom, 0.275, 0.0))
    builder = DiagramBuilder()
    c = builder.AddSystem(make_controller(ControllerConfig(mode="ftic+dob+smc")))
    f = builder.AddSystem(NanForce())
    builder.Connect(f.get_output_port(0), c.GetInputPort("load_cell.force_measured"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(q0)).get_output_port(), c.GetInputPort("ball_screw.position_measured"))
    builder.Connect(builder.AddSystem(ConstantVectorSource([30.0, 30.0])).get_output_port(), c.GetInputPort("force_reference"))
    cmd = LogVectorOutput(c.GetOutputPort("ball_screw.position_command"), builder, 1e-3)
    status = LogVectorOutput(c.GetOutputPort("controller.status"), builder, 1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(1.0)
    t = cmd.FindLog(sim.get_context()).sample_times()
    q = cmd.FindLog(sim.get_context()).data()
    s = status.FindLog(sim.get_context()).data()[0]
    assert np.all(np.isfinite(q))
    burst = (t > 0.505) & (t < 0.6)
    assert np.all(s[burst].astype(int) & Status.NONFINITE)
    assert np.allclose(q[:, burst], q[:, burst][:, :1])       # held
    assert not np.allclose(q[:, t > 0.7][:, -1], q[:, burst][:, 0])   # resumes afterwards


def test_bad_controller_input_is_refused():
    with pytest.raises(ConfigError, match="mode must be one of"):
        ControllerConfig(mode="pid")
    with pytest.raises(ConfigError, match="unknown gain preset"):
        ControllerConfig(gains="thesis-best")
    unstable = ImpedanceGains.from_thesis_units(1, 0.5, 100, 0, 0.0, 2000, 10)
    assert not loops.check_gains(unstable, 2290.0)["stable"]
    with pytest.raises(ValueError, match=r"Lambda\(s\) of Eq. \(4.14\) unstable"):
        make_controller(ControllerConfig(gains=unstable))
    make_controller(ControllerConfig(gains=unstable, allow_unstable_gains=True))  # explicit override
    with pytest.raises(ConfigError, match="gains.kd must be non-negative"):
        ControllerConfig.from_yaml("gains: {M: 1000, kd: -1}")
