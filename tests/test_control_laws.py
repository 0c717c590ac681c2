"""The control laws as the thesis derives them: the SMC's terms, the reaching premise,
anti-windup, (4.15) with M, the DOB's sample alignment and the Q filter's shape."""

import dataclasses
import math

import control
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from ropeclean_drake.model import loops
from ropeclean_drake.model.dob import q_filter_shape
from ropeclean_drake.control import PRESETS, SmcConfig
from ropeclean_drake.control.smc import equivalent_control_coefficients, sliding_mode_system
from ropeclean_drake.scenarios import run_scenario

T = 1e-3


def drive(system, error, shortfall=None):
    """Step a discrete two-input-vector system [E (2), shortfall (2)] over the rows of ``error``."""
    ctx = system.CreateDefaultContext()
    x = ctx.get_mutable_discrete_state_vector()
    out = []
    for k, e in enumerate(error):
        s = np.zeros(2) if shortfall is None else shortfall[k]
        system.get_input_port().FixValue(ctx, np.concatenate([e, s]))
        out.append(system.get_output_port().Eval(ctx).copy())
        x.SetFromVector(system.EvalUniquePeriodicDiscreteUpdate(ctx).value())
    return np.array(out)


def thesis_recursion(gains, smc, error, corrected: bool):
    """x_dc from (4.60) (FTIC, backward differences) or from the corrected (4.62), per (4.58)-(4.59)."""
    k = equivalent_control_coefficients(gains, smc, T)
    b1 = -gains.kd / T + gains.ki * T
    b2 = gains.kp + gains.kd / T + gains.ki * T
    b3 = gains.ki * T
    x = [0.0, 0.0]
    S = [0.0, 0.0]   # S_{k-1}, S_{k-2}
    e_prev = 0.0
    out = []
    for e in error:
        unit = k["unit_delayed"] * e_prev if corrected else -e
        xk = (-k["Mbar"] * x[-2] - k["Bbar"] * x[-1] + unit - b1 * e_prev - b2 * e - b3 * S[-2]) / k["Kbar"]
        x.append(xk)
        S.append(S[-1] + e)
        e_prev = e
        out.append(xk)
    return np.array(out)


def test_equivalent_control_is_ftic_with_its_unit_term_delayed():
    """The SMC's equivalent-control part equals -(eta+1) [x_dc from the corrected (4.62) minus x_dc
    from (4.60)], computed from the thesis's own recursions; and it is negligible next to FTIC."""
    gains, smc = PRESETS["thesis-sim"], SmcConfig()
    rng = np.random.default_rng(1)
    E = np.cumsum(rng.normal(0, 0.3, 3000))
    system = sliding_mode_system(dataclasses.replace(smc, switching_gain=0.0), gains, T)
    ours = drive(system, np.c_[E, -E])[:, 0]
    expected = -(gains.eta + 1) * (thesis_recursion(gains, smc, E, True) - thesis_recursion(gains, smc, E, False))
    assert np.max(np.abs(ours - expected)) < 1e-6 * np.max(np.abs(expected))
    ftic = -(gains.eta + 1) * thesis_recursion(gains, smc, E, False)
    assert np.max(np.abs(ours)) < 1e-3 * np.max(np.abs(ftic))


def test_the_printed_4_62_taken_literally_destabilises_the_loop():
    """(K2 - 1)/c S_{k-1} inside the recursion drives the impedance filter with the error's sum
    (S = int E / T): dh = (eta+1)(1-K2)/(c T) int E / (M s^2 + B s + k0). With Pn the loop's gain
    margin falls from 4.2 to 0.08 and a pole crosses into the right half-plane."""
    g, smc = PRESETS["thesis-sim"], SmcConfig()
    K2 = smc.c * smc.lam * T
    literal = control.tf([(g.eta + 1) * (1 - K2) / (smc.c * T)], [g.M, g.B, g.k0, 0.0])
    L = loops.open_loop(g) + loops.nominal_plant() * literal
    assert control.margin(L)[0] == pytest.approx(0.0795, abs=0.002)
    assert max(np.roots(np.polyadd(L.den[0][0], L.num[0][0])).real) > 1.0
    assert loops.margins(g)["gain_margin"] > 4


def test_inside_the_layer_the_smc_is_a_pi():
    """|s| < phi: dh_sw = (Ks c / phi)(E_{k-1} + lam T S_{k-2}) to the step."""
    smc = SmcConfig()
    gains = PRESETS["thesis-sim"]
    E = np.full(400, 0.5)                        # inside the 8.7 N layer for 400 steps
    ours = drive(sliding_mode_system(smc, gains, T), np.c_[E, E])[:, 0]
    eq = drive(sliding_mode_system(dataclasses.replace(smc, switching_gain=0.0), gains, T), np.c_[E, E])[:, 0]
    k = np.arange(len(E))
    s_prev = np.where(k >= 1, smc.c * 0.5 + smc.c * smc.lam * T * 0.5 * np.maximum(k - 1, 0), 0.0)
    assert np.allclose(ours - eq, smc.layer_slope * s_prev / smc.c, atol=1e-12)
    assert smc.layer_slope == pytest.approx(1.5e-3)


def test_smc_constants_follow_the_stated_rule():
    """Slope: ||W2 T||_inf <= 0.75 with Pn, FTIC and the 4.5 ms sampling delay, and 20 % more slope
    breaks it; phi far above the load-cell noise."""
    W2 = loops.uncertainty_weight()
    num, den = control.pade(0.0045, 3)
    delay = control.tf(num, den)

    def norm(slope):
        L = loops.nominal_plant() * (-loops.impedance_controller(PRESETS["thesis-sim"])
                                     + slope * control.tf([1, SmcConfig().lam], [1, 0])) * delay
        return loops.hinf_norm(W2 * L / (1 + L), w_min=0.1)[0]
    slope = SmcConfig().layer_slope
    assert norm(slope) <= 0.75 < norm(1.2 * slope)
    assert SmcConfig().boundary_layer > 100 * 0.05


def test_reaching_report_measures_the_premise_against_the_true_disturbance():
    """On the thesis's hardest sine the switching gain covers |d - d_hat| (p99) and the sliding value
    stays inside the layer: the premise of (4.64) holds where it is needed."""
    r = run_scenario("sim_sine_0.4hz_30mm", "ftic+dob+smc", "linear")
    m = r.metrics
    assert m["smc_dob_error_p99"] <= SmcConfig().switching_gain
    assert m["smc_premise_held"] >= 0.99
    assert m["smc_inside_layer"] >= 0.99
    assert 0.002 < m["smc_dob_error_p95"] < 0.02    # the DOB's leftover |1 - Q| d is millimetres


@pytest.mark.slow
def test_anti_windup_recovers_from_a_wall_step_beyond_the_stroke():
    """120 mm toward the unit (75 mm of stroke left), back at 30 mm/s: within 3 s of the wall's
    return every mode tracks within 0.5 N, and never overshoots 2 F_ref after it."""
    for mode in ("ftic", "ftic+dob", "ftic+dob+smc"):
        r = run_scenario("sim_saturation_120mm", mode, "multibody")
        during = (r.t > 2.0) & (r.t < 4.0)
        assert r.force[during].min() > 100              # the stroke really ran out
        after = r.t >= 8.0
        assert r.force[after].max() < 60.0, mode
        late = r.t >= 11.0
        assert np.abs(r.force[late] - 30.0).max() < 0.5, (mode, r.metrics["settling_time"])


@pytest.mark.parametrize("preset, value", [("thesis-sim", -0.187), ("thesis-tuned", -0.828),
                                            ("thesis-initial", -0.304)])
def test_thesis_condition_4_15_with_M(preset, value):
    g = PRESETS[preset]
    assert loops.thesis_condition_value(g, 2290.0) == pytest.approx(value, abs=1e-3)
    assert not loops.thesis_sufficient_condition(g, 2290.0)
    assert loops.check_gains(g, 2290.0)["stable"]          # Hurwitz all the same: only sufficient


def test_dob_samples_are_aligned_exactly():
    """On the linear station (= Pn), with no disturbance and no noise, a 2 Hz reference moves the
    unit while the estimate stays below 0.1 % of the motion (a misaligned DOB leaves ~4 %)."""
    from ropeclean_drake.control import ControllerConfig, make_controller
    from ropeclean_drake.station import StationConfig, make_station
    from pydrake.systems.primitives import Adder
    b = DiagramBuilder()
    st = b.AddSystem(make_station(StationConfig.from_yaml("kind: linear\nload_cell: {noise_std: 0.0}")))
    c = b.AddSystem(make_controller(ControllerConfig(mode="ftic+dob", gains="thesis-tuned")))
    for n in ("load_cell.force_measured", "ball_screw.position_measured"):
        b.Connect(st.GetOutputPort(n), c.GetInputPort(n))
    b.Connect(c.GetOutputPort("ball_screw.position_command"), st.GetInputPort("ball_screw.position_command"))
    ref = b.AddSystem(Sine(np.array([0.4, 0.25]), np.full(2, 2 * math.pi * 2.0), np.zeros(2), 2))
    add = b.AddSystem(Adder(2, 2))
    b.Connect(ref.get_output_port(0), add.get_input_port(0))
    b.Connect(b.AddSystem(ConstantVectorSource([30.0, 30.0])).get_output_port(), add.get_input_port(1))
    b.Connect(add.get_output_port(), c.GetInputPort("force_reference"))
    b.Connect(b.AddSystem(ConstantVectorSource([0.0, 0.0])).get_output_port(), st.GetInputPort("sim.wall_offset"))
    b.Connect(b.AddSystem(ConstantVectorSource([0.0])).get_output_port(), st.GetInputPort("brush.speed_command"))
    est = LogVectorOutput(c.GetOutputPort("dob.estimate"), b, T)
    u = LogVectorOutput(c.GetOutputPort("controller.applied_correction"), b, T)
    sim = Simulator(b.Build())
    sim.AdvanceTo(3.0)
    d_hat = est.FindLog(sim.get_context()).data()[:, 1000:]
    motion = u.FindLog(sim.get_context()).data()[:, 1000:]
    assert np.max(np.abs(motion)) > 1e-5
    ratio = np.max(np.abs(d_hat)) / np.max(np.abs(motion))
    assert ratio < 1e-3, ratio


def test_q_filter_cutoff_definition_and_peak():
    b = q_filter_shape(2.0, "butterworth")
    assert b["peak"] == pytest.approx(2.16, abs=0.01) and b["peak_hz"] == pytest.approx(1.69, abs=0.01)
    assert b["minus_3db_hz"] == pytest.approx(3.11, abs=0.01)
    n = q_filter_shape(2.0, "binomial")
    assert n["peak"] == pytest.approx(1.43, abs=0.01) and n["minus_3db_hz"] == pytest.approx(2.66, abs=0.01)


def test_tustin_and_backward_difference_errors_at_10_hz():
    """FTIC's Tustin discretisation against C(s) at 10 Hz, and the thesis's backward differences (4.58)."""
    from ropeclean_drake.control.impedance import ftic_system
    g = PRESETS["thesis-sim"]
    z = np.exp(2j * math.pi * 10.0 * T)
    sys_ = ftic_system(g, T)
    A, B, C, D = sys_.A(), sys_.B(), sys_.C(), sys_.D()
    tustin = (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0]
    exact = -complex(loops.impedance_controller(g)(2j * math.pi * 10.0))
    backward = -complex(loops.impedance_controller(g)((1 - 1 / z) / T))
    assert abs(tustin / exact - 1) == pytest.approx(0.00056, abs=0.00005)
    assert abs(backward / exact - 1) == pytest.approx(0.053, abs=0.002)
