"""The DOB's and the SMC's settings scheduled on the brush's commanded speed
(``control.brush_schedule``): the stage in force, the refusals, what gets built, and the takeover
the ``robust`` preset's stage prevents."""

import numpy as np
import pytest

from ropeclean_drake.analysis.disturbance_response import predict_draw
from ropeclean_drake.physics.brush import BRUSH_PRESETS_M
from ropeclean_drake.config import ConfigError, load_dataclass
from ropeclean_drake.control import ControllerConfig, DobConfig, make_controller
from ropeclean_drake.control.brush_schedule import stage_ranges
from ropeclean_drake.control.dob import dob_estimator_system
from ropeclean_drake.control.designs import controller_overrides
from ropeclean_drake.montecarlo.distributions import draw, load_distributions
from ropeclean_drake.montecarlo.tasks import run_draw

SCHEDULE = [{"above_rpm": 165.0, "dob": {"cutoff_hz": 2.0}, "smc": {"boundary_layer": 12.0}},
            {"above_rpm": 250.0, "dob": {"cutoff_hz": 1.5}}]


def _config(**changes):
    return load_dataclass(ControllerConfig, {"mode": "ftic+dob+smc", "gains": "thesis-sim",
                                             "brush_schedule": SCHEDULE, **changes}, "controller")


@pytest.mark.parametrize("rpm, cutoff, layer", [(None, 1.3, 13e-3 / 1.5e-3), (0.0, 1.3, 13e-3 / 1.5e-3),
                                                (165.0, 1.3, 13e-3 / 1.5e-3), (165.5, 2.0, 12.0),
                                                (250.0, 2.0, 12.0), (300.0, 1.5, 13e-3 / 1.5e-3)])
def test_the_stage_in_force_is_the_last_below_the_brush_speed(rpm, cutoff, layer):
    """Each stage replaces the design's own settings (stages do not add up)."""
    c = _config(brush_rpm=rpm).scheduled()
    assert (c.dob.cutoff_hz, c.smc.boundary_layer, c.brush_schedule) == (pytest.approx(cutoff), pytest.approx(layer), [])
    assert c.dob.kind == "butterworth" and c.smc.switching_gain == 13e-3   # what a stage leaves alone


def test_the_speed_ranges_cover_the_brush_speeds_with_each_stage():
    ranges = [(lo, hi, dob.cutoff_hz) for lo, hi, dob, _ in stage_ranges(_config(), 100.0, 300.0)]
    assert ranges == [(100.0, 165.0, 1.3), (165.0, 250.0, 2.0), (250.0, 300.0, 1.5)]


@pytest.mark.parametrize("schedule, words", [
    ([{"above_rpm": 200.0}, {"above_rpm": 150.0}], "increase"),
    ([{"above_rpm": -1.0}], "above_rpm"),
    ([{"above_rpm": 200.0, "dob": {"cutof_hz": 2.0}}], "brush_schedule[0].dob"),
    ([{"above_rpm": 200.0, "dob": {"cutoff_hz": -2.0}}], "cutoff_hz"),
    ([{"above_rpm": 200.0, "smc": {"c": 0.0}}], "smc"),
])
def test_a_bad_schedule_is_refused_when_loaded(schedule, words):
    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        _config(brush_schedule=schedule)


def test_a_negative_brush_speed_is_refused():
    with pytest.raises(ConfigError, match="brush_rpm"):
        _config(brush_rpm=-10.0)


def test_the_controller_is_built_with_the_stages_observer():
    controller = make_controller(_config(brush_rpm=200.0))
    built = controller.GetSubsystemByName("dob_estimator")
    expected = dob_estimator_system(DobConfig(cutoff_hz=2.0), 1e-3)
    np.testing.assert_allclose(built.A(), expected.A())
    np.testing.assert_allclose(built.C(), expected.C())


def test_the_robust_stage_prevents_a_takeover_on_a_stiff_wall_under_a_fast_brush():
    """Draw 470 of seed 21 (0.4 Hz 30 mm sine, general brush at 215 rpm, ke x 1.58, be x 0.34): with
    the DOB's 3.8 Hz cut-off the linear loop predicts a force peak above the supervisor's 30 N margin
    (35.6 N) and the supervisor takes over; the stage's 2 Hz brings the prediction under it
    (25.6 N), and the run through. The SMC's switching cycle is not in the linear prediction
    (README), only in the run. (The stage the tuner's first search chose, 2.2 Hz above 162 rpm,
    takes this draw through too; it lost draw 180, this test's draw before, in both modes.)"""
    params = draw(load_distributions(), 21, 470, "general")
    robust = controller_overrides("robust")
    assert params["brush_rpm"] > robust["brush_schedule"][0]["above_rpm"]
    unscheduled = {**robust, "brush_schedule": []}
    design = load_dataclass(ControllerConfig, {**robust, "brush_rpm": params["brush_rpm"]}, "controller")
    stage = design.scheduled()
    eccentricity = params["brush_amplitude_scale"] * BRUSH_PRESETS_M["general"]
    peaks = [predict_draw(design.impedance_gains(), dob, params, [(0.03, 0.4)],
                          eccentricity)["peak"] for dob in (design.dob, stage.dob)]
    assert peaks[0] > 30.0 > peaks[1]
    for mode in ("ftic+dob", "ftic+dob+smc"):
        without = run_draw("sim_sine_0.4hz_30mm_brush", mode, "linear", params, unscheduled)
        scheduled = run_draw("sim_sine_0.4hz_30mm_brush", mode, "linear", params, robust)
        assert (without["error"], scheduled["error"]) == ("", "")
        assert without["took_over"] is True and scheduled["took_over"] is False, mode
        assert scheduled["std"] < 0.25 * without["std"], mode


def test_the_bench_runs_a_design_with_the_stage_of_its_brush_speed(tmp_path):
    """``bench --gains robust``: under a 200 rpm brush the emulated bench's controller is built with
    the stage's DOB and SMC (its log says so), under the thesis's 100 rpm with the design's own; a
    bad design is refused before the bus is opened."""
    import yaml

    from ropeclean_drake.realtime.runner import run_bench
    design = controller_overrides("robust")
    stage = design["brush_schedule"][0]
    for rpm, dob, smc in ((200.0, stage["dob"], {**design["smc"], **stage["smc"]}), (100.0, design["dob"], design["smc"])):
        scenario = tmp_path / f"brush_{rpm:g}.yaml"
        scenario.write_text(yaml.safe_dump({"name": "bench_brush", "duration": 0.3, "brush": "general",
                                            "brush_rpm": rpm, "wall": []}))
        result = run_bench(scenario=str(scenario), mode="ftic+dob+smc", realtime=False, log_path=tmp_path / "log.csv",
                           controller_overrides=design)
        assert result.exit_code == 0, result.stopped_by
        line = next(l for l in (tmp_path / "log.csv").read_text().splitlines() if l.startswith("# controller"))
        assert f"DOB binomial {dob['cutoff_hz']:.3g} Hz" in line and f"layer {smc['boundary_layer']:.3g} N" in line
        assert f"brush schedule at {rpm:g} rpm" in line
    with pytest.raises(ConfigError, match="smc"):
        run_bench(scenario=str(scenario), controller_overrides={**design, "smc": {"boundary_layer": -1.0}},
                  log_path=tmp_path / "bad.csv")
    assert not (tmp_path / "bad.csv").exists()
