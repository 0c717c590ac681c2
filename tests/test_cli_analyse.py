"""What a new user tripped on: gains unstable with the plant, margin frequencies, the
default cut-off against the whole-loop test, and one overall verdict from ``analyse``."""

import warnings

import numpy as np
import pytest

from ropeclean_drake.model import loops
from ropeclean_drake.cli.analysis import overall_verdict, verdict_lines
from ropeclean_drake.control import PRESETS, ControllerConfig, DobConfig, ImpedanceGains, RobustnessWarning, make_controller

UNSTABLE_WITH_PLANT = ImpedanceGains.from_thesis_units(1, 50, 100, 6, 0.06, 500, 6)


def test_gains_unstable_with_the_plant_are_refused():
    assert loops.check_gains(UNSTABLE_WITH_PLANT, 2290.0)["stable"]          # Lambda(s) alone passes
    loop = loops.check_loop(UNSTABLE_WITH_PLANT)
    assert not loop["stable"] and loop["zeta"] < 0
    with pytest.raises(ValueError, match=r"loop closed around the plant Pn \(4.23\) is unstable.*gain margin"):
        make_controller(ControllerConfig(mode="ftic", gains=UNSTABLE_WITH_PLANT))
    make_controller(ControllerConfig(mode="ftic", gains=UNSTABLE_WITH_PLANT, allow_unstable_gains=True))


def test_margins_are_read_where_they_are_defined():
    g = PRESETS["thesis-tuned"]
    m = loops.margins(g)
    L = loops.open_loop(g)
    w_pc, w_gc = m["w_phase_crossover"], m["w_gain_crossover"]
    assert np.degrees(np.angle(complex(L(1j * w_pc)))) == pytest.approx(-180.0, abs=0.5) or \
        np.degrees(np.angle(complex(L(1j * w_pc)))) == pytest.approx(180.0, abs=0.5)
    assert abs(complex(L(1j * w_pc))) == pytest.approx(1 / m["gain_margin"], rel=1e-3)
    assert abs(complex(L(1j * w_gc))) == pytest.approx(1.0, rel=1e-3)
    assert w_pc == pytest.approx(28.2, abs=0.1) and w_gc == pytest.approx(2.66, abs=0.01)


def test_default_cutoff_passes_the_whole_loop_test_for_every_preset():
    fc = DobConfig().cutoff_hz
    for name, g in PRESETS.items():
        assert loops.robust_stability([fc], g, "butterworth")[0]["WT_stable"], name


def test_an_uncertified_cutoff_warns_once():
    from ropeclean_drake.control import builder
    builder._WARNED.clear()
    config = ControllerConfig(mode="ftic+dob", dob=DobConfig(cutoff_hz=2.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_controller(config)
        make_controller(config)
    robust = [w for w in caught if issubclass(w.category, RobustnessWarning)]
    assert len(robust) == 1 and "1.85" in str(robust[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobustnessWarning)
        make_controller(ControllerConfig(mode="ftic+dob"))                 # the default is certified


def test_analyse_ends_with_one_verdict():
    bad = "\n".join(verdict_lines(UNSTABLE_WITH_PLANT, 2290.0))
    assert "loop with Pn (4.23): UNSTABLE" in bad and "REFUSED" in bad
    good = "\n".join(verdict_lines(PRESETS["thesis-tuned"], 2290.0))
    assert "gain margin 25.5" in good and "phase crossover 28.2 rad/s" in good
    assert "gain crossover 2.66 rad/s" in good and "passes" in good and "usable" in good


def test_analyse_verdict_judges_the_requested_cutoffs():
    text = "\n".join(verdict_lines(PRESETS["thesis-sim"], 2290.0, [1.0, 2.0]))
    assert "requested cut-offs (butterworth): 1 Hz passes, 2 Hz FAILS" in text


def test_the_overall_verdict_does_not_call_an_uncertified_design_plainly_usable():
    assert overall_verdict(False, True) == "REFUSED by make_controller"
    assert overall_verdict(True, False) == "usable, but NOT certified over the plant band"
    assert overall_verdict(True, True) == overall_verdict(True) == "usable"
    text = "\n".join(verdict_lines(PRESETS["thesis-tuned"], 2290.0, certified=False))
    assert "over the plant band (4.23): NOT certified" in text and "overall: usable, but NOT certified" in text


def test_the_verdict_names_what_fails_over_the_band():
    text = overall_verdict(True, False, ["2 of 27 plants of the band unstable",
                                         "predicted ripple 665 N with ftic+dob at 100-300 rpm > the supervisor's 30 N margin"])
    assert text.startswith("usable, but NOT certified over the plant band: 2 of 27") and "665 N" in text
    assert overall_verdict(True, True, ["predicted ripple 40 N"]).startswith("usable, but NOT certified")
    assert overall_verdict(False, False, ["anything"]) == "REFUSED by make_controller"


def test_a_bad_cutoff_is_refused_before_anything_prints(capsys):
    from ropeclean_drake.cli import main
    for bad in ("-1", "0", "nan", "inf", "fast"):
        with pytest.raises(SystemExit) as stop:
            main(["analyse", "--cutoff", "1", bad])
        assert stop.value.code == 2
        captured = capsys.readouterr()
        assert captured.out == "" and "--cutoff" in captured.err


def test_gains_unstable_now_are_refused_with_their_thresholds_named(tmp_path, capsys):
    """ki = 600 with kp 6, kd 0.06, eta 6: the loop with Pn is unstable, so no threshold is NaN:
    each says 'unstable now', the root loci say so in their titles, and the exit code is 1."""
    from ropeclean_drake import report
    from ropeclean_drake.cli import main
    gains = tmp_path / "g600.yaml"
    gains.write_text("units: thesis\nbase: thesis-tuned\nki: 600\n")
    assert main(["analyse", "--gains", str(gains), "--cutoff", "1", "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    table = out.split("Gain at which the loop loses stability")[1].split("thesis (Sec. 4.1.3")[0]
    assert "nan" not in table and table.count("unstable now") == 4
    assert "overall: REFUSED by make_controller" in out
    assert report.root_locus_title("ki", float("nan")) == "ki (unstable at these gains)"
    assert report.root_locus_title("kd", float("inf")) == "kd (stable for all)"
    assert report.root_locus_title("ki", 185.5) == "ki (unstable above 185.5)"
