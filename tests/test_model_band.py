"""The loop over many plants at once (``model.band``, ``model.polynomials``) against the one-plant
functions of ``model.loops`` and python-control, plant by plant."""

import control
import numpy as np
import pytest

from ropeclean_drake.analysis.disturbance_response import predict_draw, predict_draws, wall_response
from ropeclean_drake.analysis.robust_design import Requirements, band_plants
from ropeclean_drake.control import PRESETS
from ropeclean_drake.control.smc import SmcConfig
from ropeclean_drake.model import band, loops, polynomials
from ropeclean_drake.model.dob import DobConfig


def test_polynomial_rows_multiply_add_and_evaluate_as_numpy_does():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 4))
    s = rng.normal(size=(5, 6)) + 1j * rng.normal(size=(5, 6))
    for n in range(5):
        assert np.allclose(polynomials.multiply(a, b)[n], np.polymul(a[n], b[n]), rtol=1e-14)
        assert np.allclose(polynomials.subtract(a, b)[n], np.polysub(a[n], b[n]), rtol=1e-14)
        assert np.allclose(polynomials.evaluate(b, s)[n], np.polyval(b[n], s[n]), rtol=1e-13)


def test_the_rows_hurwitz_verdict_is_routh_hurwitzs_including_the_marginal_cases():
    rng = np.random.default_rng(1)
    def conjugate_pairs(re, im):
        return np.concatenate([re + 1j * im, re - 1j * im])
    rows = [np.poly(conjugate_pairs(rng.normal(size=3) - 0.8, rng.normal(size=3))).real
            for _ in range(300)]                          # random real polynomials of degree 6, either verdict
    rows += [np.polymul([1, 0, 1], [1, 3, 5, 2, 1]),       # roots on the imaginary axis: a zero row
             [1, 1, 2, 2, 3, 1, 1],                         # a zero pivot
             np.polymul([1, 0], [1, 2, 3, 4, 5, 6]),        # a root at 0
             np.poly([-1, -2, -3, -4, -5, -6])]             # stable
    rows = np.array(rows, float)
    verdicts = polynomials.hurwitz(rows)
    assert list(verdicts) == [loops.routh_hurwitz(p)["stable"] for p in rows]
    assert 0 < verdicts.sum() < len(rows) and verdicts[-1] and not verdicts[-4:-1].any()
    with pytest.raises(ValueError, match="non-finite"):
        polynomials.hurwitz([[1.0, np.nan, 1.0]])


@pytest.mark.parametrize("dob", [None, DobConfig(cutoff_hz=1.3), DobConfig(cutoff_hz=4.0, kind="binomial")])
def test_the_band_loops_verdicts_and_margins_are_the_one_plant_functions(dob):
    """Over the band's 27 plants and every preset: ``band.loops_stable`` is ``loops.loop_stable``
    and ``band.margins`` is python-control's ``margin`` of the same L (the effective plant without
    minreal's cancellation) to 1e-9."""
    scales = np.array([p[:3] for p in band_plants(Requirements(), transfer_functions=False)])
    Np, Dp = loops.plant_rows(*scales.T)
    for gains in PRESETS.values():
        stable = band.loops_stable(gains, Np, Dp, dob)
        assert list(stable) == [loops.loop_stable(gains, loops.plant_in_band(*p), dob) for p in scales]
        num, den = loops.open_loop_rows(gains, Np, Dp, dob)
        m = band.margins(num, den)
        for n in range(len(scales)):
            P = loops.plant_in_band(*scales[n])
            inner = loops.dob_inner_loop(loops.dob_q_filter(dob), P, loops.nominal_plant()) if dob else 1
            L = P / inner * -loops.impedance_controller(gains)   # without minreal's approximate cancellation
            assert np.allclose(control.tf(num[n], den[n])([0.3j, 2j, 30j]), L([0.3j, 2j, 30j]), rtol=1e-12)
            gm, pm, w_gm, w_pm = control.margin(control.tf(num[n], den[n]))
            assert np.allclose([m["gain_margin"][n], m["phase_margin_deg"][n]], [gm, pm], rtol=1e-9, equal_nan=True)
            assert np.allclose([m["w_phase_crossover"][n], m["w_gain_crossover"][n]], [w_gm, w_pm], rtol=1e-9,
                               equal_nan=True)


def test_many_draws_predicted_at_once_are_each_draw_predicted_alone_and_python_controls_response():
    """``predict_draws`` of 6 draws equals ``predict_draw`` of each, and ``wall_response`` (no
    delay) equals F/w = (1 - Q) Pd / (1 - Q + Q P/Pn) / (1 + P_eff C) built of python-control
    transfer functions, evaluated at the same frequencies."""
    rng = np.random.default_rng(2)
    draws = [{"a0_scale_left": rng.uniform(0.98, 1.02), "a0_scale_right": rng.uniform(0.98, 1.02),
              "be_scale": rng.uniform(0.1, 2.0), "ke_scale": rng.uniform(0.5, 1.6), "brush_rpm": rng.uniform(100, 300)}
             for _ in range(6)]
    gains, dob, smc = PRESETS["thesis-sim"], DobConfig(cutoff_hz=1.3), SmcConfig()
    ecc = np.array([0.0, 3e-3, 1e-3, 2e-3, 0.0, 4e-3])
    many = predict_draws(gains, dob, draws, [(0.03, 0.4), (0.01, 0.1)], ecc, smc, 1.7)
    for n, d in enumerate(draws):
        one = predict_draw(gains, dob, d, [(0.03, 0.4), (0.01, 0.1)], ecc[n], smc, 1.7)
        assert [many[k][n] for k in ("std", "peak", "speed")] == [one[k] for k in ("std", "peak", "speed")]
    f = np.array([0.1, 0.4, 2.5, 4.0])
    scales = (np.array([1.01, 0.99]), np.array([0.3, 1.5]), np.array([0.7, 1.4]))
    F, u = wall_response(gains, dob, scales, f, delay=0.0)
    from ropeclean_drake.analysis.disturbance_response import _wall_push_to_force
    for n in range(2):
        P = loops.plant_in_band(*(v[n] for v in scales))
        Pd = control.tf(*_wall_push_to_force(scales[2][n], scales[1][n]))
        Q, inner = loops.dob_q_filter(dob), loops.dob_inner_loop(loops.dob_q_filter(dob), P, loops.nominal_plant())
        expected = ((1 - Q) / inner * Pd / (1 + P / inner * -loops.impedance_controller(gains)))(2j * np.pi * f)
        assert np.allclose(F[n], expected, rtol=1e-9)
        assert np.allclose(u[n], (expected - Pd(2j * np.pi * f)) / P(2j * np.pi * f), rtol=1e-9)
