"""Routh-Hurwitz and the thesis's transfer functions (Sec. 4.1.2, 4.2.1)."""

import numpy as np
import pytest

from ropeclean_drake.model import loops
from ropeclean_drake.model.dob import DobConfig
from ropeclean_drake.control import PRESETS


@pytest.mark.parametrize("ke", [1.0, 10.0, 2290.0, 1e5, 1e7])
def test_routh_verdict_matches_numpy_roots_for_the_thesis_gains(ke):
    for gains in PRESETS.values():
        verdict = loops.check_gains(gains, ke)
        assert verdict["stable"] == bool(np.all(np.roots(verdict["polynomial"]).real < 0))


def test_routh_counts_right_half_plane_roots():
    unstable = np.poly([-1.0, 2.0, 3.0 + 1j, 3.0 - 1j])
    v = loops.routh_hurwitz(unstable)
    assert not v["stable"] and v["sign_changes"] == 3
    assert loops.routh_hurwitz(np.poly([-1, -2, -3]))["stable"]


def test_routh_special_cases():
    # zero in the first column: s^4 + s^3 + 2 s^2 + 2 s + 3 has two RHP roots
    v = loops.routh_hurwitz([1, 1, 2, 2, 3])
    assert not v["stable"] and v["sign_changes"] == 2
    # zero row: (s^2 + 1)(s + 1) has roots on the imaginary axis: marginal, not stable
    v = loops.routh_hurwitz(np.polymul([1, 0, 1], [1, 1]))
    assert v["marginal"] and not v["stable"]
    with pytest.raises(ValueError, match="empty"):
        loops.routh_hurwitz([])


def test_thesis_condition_is_sufficient_not_necessary():
    g = PRESETS["thesis-sim"]
    # (4.15) fails at low ke but Lambda is still Hurwitz there: the condition is conservative.
    assert not loops.thesis_sufficient_condition(g, 1.0)
    assert loops.check_gains(g, 1.0)["stable"]


def test_q_filter_shape_and_bad_input():
    for kind in ("butterworth", "binomial"):
        Q = loops.q_filter(2.0, kind)
        assert abs(complex(Q(0)) - 1) < 1e-12
        assert abs(complex(Q(2j * np.pi * 50))) < 0.01
        num, den = Q.num[0][0], Q.den[0][0]
        assert len(den) - len(num) == 3   # relative degree 3
    with pytest.raises(ValueError, match="positive"):
        loops.q_filter(-1.0)
    with pytest.raises(ValueError, match="kind"):
        loops.q_filter(1.0, "chebyshev")


def test_final_values_vanish():
    for gains in PRESETS.values():
        assert loops.final_values(gains, 2290.0) == {"wall_step": 0.0, "reference_step": 0.0}


def test_ki_threshold_matches_the_thesis_root_locus_with_the_plant():
    """Sec. 4.1.3 found the loop unstable for ki > ~200 from ki=5, kd=0.01, kp=5, eta=5."""
    from ropeclean_drake.analysis import rootlocus
    start = PRESETS["thesis-initial"]
    with_plant = rootlocus.stability_threshold(start, "ki", 2290.0, "plant")
    ideal = rootlocus.stability_threshold(start, "ki", 2290.0, "ideal")
    assert 160 < with_plant < 220          # thesis: ~200
    assert ideal > 3 * with_plant          # Lambda(s) alone (ideal position loop) is far too optimistic
    # at the threshold a pole pair sits on the imaginary axis
    import dataclasses
    p = rootlocus.poles(dataclasses.replace(start, ki=with_plant), 2290.0, "plant")
    assert abs(max(p.real)) < 1e-2 * abs(p[np.argmax(p.real)])
    tuned = rootlocus.dominant_damping(PRESETS["thesis-tuned"], 2290.0, "plant")
    assert 0.5 <= tuned["zeta"] < 1 and tuned["overshoot_percent"] < 25


def test_robust_stability_against_cutoff():
    rows = {r["fc_hz"]: r for r in loops.robust_stability([1, 2, 3], PRESETS["thesis-sim"], "butterworth")}
    assert rows[1]["WQ_stable"] and rows[2]["WQ_stable"] and not rows[3]["WQ_stable"]   # thesis: 1-2 Hz ok, 3 Hz not
    for r in rows.values():
        assert r["WQ_whole"] >= 1.0 - 1e-9        # W2(0) Q(0) = 1: never strictly below 1 on the whole axis
    largest = loops.largest_stable_cutoff(None, "butterworth")
    assert 2.0 < largest < 3.0
    assert loops.largest_stable_cutoff(None, "binomial") > largest   # binomial Q peaks less
    whole_loop = loops.largest_stable_cutoff(PRESETS["thesis-sim"], "butterworth", key="WT")
    assert 1.0 < whole_loop < largest


def test_margins_are_positive_for_the_thesis_gains():
    m = loops.margins(PRESETS["thesis-sim"])
    assert m["gain_margin"] > 1 and m["phase_margin_deg"] > 30


def test_drake_linearisation_equals_the_analytic_closed_loop():
    from ropeclean_drake.analysis import crosscheck
    f = np.logspace(-2, 1, 15)
    for preset in ("thesis-sim", "thesis-tuned"):
        g = PRESETS[preset]
        for dob in (None, DobConfig(cutoff_hz=2.0)):
            drake = crosscheck.drake_response(g, f, dob)
            analytic = loops.closed_loop_from_reference(g, dob)(2j * np.pi * f)
            assert np.max(np.abs(np.abs(drake) / np.abs(analytic) - 1)) < 0.01


def test_bad_analysis_input(tmp_path):
    import control
    from ropeclean_drake.config import ConfigError
    from ropeclean_drake.control import ImpedanceGains
    with pytest.raises(ValueError, match="not proper"):
        loops.hinf_norm(control.tf([1, 0, 0], [1, 1]))
    with pytest.raises(ValueError, match="not a transfer function"):
        loops.validate_transfer_function([])
    with pytest.raises(ValueError, match="positive"):
        loops.q_filter(0.0)
    gains = tmp_path / "gains.yaml"
    gains.write_text("M: 1000\nB: 50000\nk0: 100000\nkp: 20\nkd: 0.01\n")
    with pytest.raises(ConfigError, match=r"missing gain\(s\) \['ki', 'eta'\]"):
        ImpedanceGains.load(str(gains))
    gains.write_text("units: thesis\nM: 1\nB: 50\nK: 100\nkp: 20\nkd: 0.01\nki: 10\neta: 10\n")
    assert ImpedanceGains.load(str(gains)) == PRESETS["thesis-sim"]


def test_analyse_command_prints_and_draws(tmp_path, capsys):
    from ropeclean_drake.cli import main
    assert main(["analyse", "--cutoff", "1", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "largest stable cut-off" in out and "Drake Linearize" in out
    for name in ("root_locus.png", "bode.png", "robust_stability.png"):
        assert (tmp_path / name).stat().st_size > 10000


def test_which_test_admits_a_cutoff():
    """With the Sec. 5.2 gains the thesis's own test (4.35) admits Butterworth cut-offs up to 2.18 Hz, the
    whole-loop test (4.46) up to 1.35 Hz: both admit 0.5-1.3 Hz, only (4.35) 1.5 and 2 Hz, neither 2.5 Hz."""
    g = PRESETS["thesis-sim"]
    verdicts = {fc: loops.admitting_tests(g, DobConfig(cutoff_hz=fc)) for fc in (0.5, 1.0, 1.3, 1.5, 2.0, 2.5)}
    assert verdicts == {0.5: "both", 1.0: "both", 1.3: "both", 1.5: "(4.35)", 2.0: "(4.35)", 2.5: "neither"}
    assert 2.1 < loops.largest_stable_cutoff(None, "butterworth") < 2.25
    assert 1.3 < loops.largest_stable_cutoff(g, "butterworth", key="WT") < 1.4
