"""Certificates over the plant band and the robust tuner."""

import dataclasses

import numpy as np
import pytest
import yaml

from ropeclean_drake.analysis.robust_design import Requirements, band_plants, certificates
from ropeclean_drake.config import ConfigError
from ropeclean_drake.model import loops
from ropeclean_drake.model.dob import DobConfig
from ropeclean_drake.model.gains import ImpedanceGains
from ropeclean_drake.montecarlo.tasks import contact_overrides
from ropeclean_drake.scenarios import load_scenario, run_scenario

def test_a_band_plant_the_certificate_calls_unstable_is_unstable_in_the_simulated_loop():
    """thesis-tuned with the 1.3 Hz DOB: the corner a0 x 0.98, b1 x 0.1, ke x 1.6 has a pole at
    +0.15 1/s, 1.67 Hz (delay-free analysis). On the linear station, at rest against the wall, its
    force oscillation grows ~100-fold in 20 s; with the nominal plant it stays put."""
    gains = ImpedanceGains.load("thesis-tuned")
    P = loops.plant_in_band(0.98, 0.1, 1.6)
    roots = np.roots(loops.loop_polynomial(gains, P, DobConfig(cutoff_hz=1.3)))
    worst = roots[np.argmax(roots.real)]
    assert 0.1 < worst.real < 0.2 and abs(worst.imag) / (2 * np.pi) == pytest.approx(1.67, abs=0.05)
    assert not certificates(gains, DobConfig(cutoff_hz=1.3))["ok"]
    scenario = dataclasses.replace(load_scenario("sim_sine_0.4hz_30mm"), wall=[], duration=30.0, window=(1.0, 30.0),
                                   gains="thesis-tuned")
    growth = {}
    for label, station in (("corner", contact_overrides("linear", 1.6, 0.1, (0.98, 0.98))), ("nominal", {})):
        r = run_scenario(scenario, "ftic+dob", "linear", station_overrides=station,
                         controller_overrides={"allow_unstable_gains": True})
        f, t = r.force[:, 0], r.t
        growth[label] = np.std(f[(t > 25) & (t < 30)]) / np.std(f[(t > 5) & (t < 10)])
    assert growth["corner"] > 20 and growth["nominal"] < 2


def test_the_band_grid_spans_the_band_and_the_thesis_presets_fail_it():
    req = Requirements()
    plants = band_plants(req)
    assert len(plants) == 27
    assert {p[0] for p in plants} == {0.98, 1.0, 1.02} and {p[2] for p in plants} >= {0.5, 1.6}
    for name in ("thesis-sim", "thesis-tuned"):
        c = certificates(ImpedanceGains.load(name), DobConfig(cutoff_hz=1.3))
        assert c["lambda_hurwitz"] and c["band_unstable"] >= 1 and not c["ok"]
        assert c["violations"]["band_unstable"] > 0


@pytest.mark.slow
def test_the_tuner_simulates_only_certified_designs_and_writes_a_loadable_controller(tmp_path, short_scenario, dask_cluster):
    client = dask_cluster
    from ropeclean_drake.control import ControllerConfig
    from ropeclean_drake.control.designs import controller_overrides
    from ropeclean_drake.control.smc import SmcConfig
    from ropeclean_drake.montecarlo.space import NOMINAL_TOLERANCE, design_certificates
    from ropeclean_drake.montecarlo.tune import tune, write_design

    scenario = short_scenario
    result = tune(budget=3, seed=3, draws=1, client=client, progress=False, scenarios=[str(scenario)],
                  nominal_scenarios=[str(scenario)], verify_plant="linear", verify_top=2,
                  verify_scenarios=[str(scenario)], screen=16, screen_draws=20, stress=2)
    trials = result["trials"]
    assert len(trials) == 16 and sum(t["simulated"] for t in trials) == 3
    assert all(t["feasible"] for t in trials if t["simulated"]) and not all(t["feasible"] for t in trials)
    # the simulated ones are the screen's best certified
    certified = sorted(t["screen"] for t in trials if t["feasible"])
    assert sorted(t["screen"] for t in trials if t["simulated"]) == certified[:3]
    assert result["screen"] in certified[:3]
    assert result["stress"] == 2 and len(result["p95"]) == 2
    assert design_certificates(result["design"])["ok"]
    smc = result["design"]["smc"]   # the layer's slope within SmcConfig's rule
    assert smc["switching_gain"] / smc["boundary_layer"] <= SmcConfig().layer_slope * (1 + 1e-9)
    # the nominal table and the verification agree with their verdicts
    ours = {case: v[0] / v[1] - 1 for case, v in result["nominal"].items()}
    assert (max(ours.values()) - NOMINAL_TOLERANCE <= 0) == (result["nominal_excess"] <= 0)
    assert set(result["verified"]) == {(str(scenario), m) for m in ("ftic+dob", "ftic+dob+smc")}
    worst = max(v[0] / v[1] for v in result["verified"].values())
    assert result["verified_ok"] == (worst <= 1 + NOMINAL_TOLERANCE)
    path = tmp_path / "robust.yaml"
    write_design(result, path)
    overrides = controller_overrides(str(path))
    assert set(overrides) == {"gains", "dob", "smc"}
    config = ControllerConfig.from_yaml(str(path))
    assert config.impedance_gains().kp == pytest.approx(result["design"]["gains"]["kp"])
    assert config.dob.cutoff_hz == pytest.approx(result["design"]["dob"]["cutoff_hz"])
    r = run_scenario(str(scenario), "ftic+dob+smc", "linear", controller_overrides=overrides)
    assert 0 < r.metrics["std"] < 20
    assert yaml.safe_load(path.read_text())["smc"]["c"] == 1.0


def test_the_stress_draws_are_the_harshest_brushes_of_the_pool():
    """ke x eccentricity x speed ranks a brushed scenario's draws; ke alone an unbrushed one's."""
    from ropeclean_drake.montecarlo.distributions import draw, load_distributions
    from ropeclean_drake.montecarlo.sample import brush_severity, stress_draws
    dist = load_distributions("default")
    brushed, bare = "sim_sine_0.4hz_30mm_brush", "sim_sine_0.1hz_30mm"
    pool = {brushed: [draw(dist, 5, i, "general") for i in range(50)], bare: [draw(dist, 5, i) for i in range(50)]}
    picked = stress_draws(pool, 5)
    for scenario, is_brushed in ((brushed, True), (bare, False)):
        severity = sorted((brush_severity(d, is_brushed) for d in pool[scenario]), reverse=True)
        assert [brush_severity(d, is_brushed) for d in picked[scenario]] == severity[:5]
    assert [d["ke_scale"] for d in picked[bare]] == sorted((d["ke_scale"] for d in pool[bare]), reverse=True)[:5]
    top = picked[brushed][0]
    assert top["ke_scale"] * top["brush_amplitude_scale"] * top["brush_rpm"] == pytest.approx(
        max(d["ke_scale"] * d["brush_amplitude_scale"] * d["brush_rpm"] for d in pool[brushed]))


def test_the_default_requirements_are_the_band_of_the_default_distributions():
    """The certificates' band is read from the Monte-Carlo's contact table, and the defaults match it."""
    from ropeclean_drake.analysis.robust_design import Requirements
    from ropeclean_drake.montecarlo import load_distributions
    assert Requirements.covering(load_distributions("default")) == Requirements()
    climbing = Requirements.covering(load_distributions("climbing"))
    assert climbing.ke_scale == Requirements().ke_scale   # climbing.yaml changes the wall, not the contact


def test_the_tuner_s_nominal_runs_give_drake_s_numbers_on_the_batched_engine(short_scenario):
    """``tune.nominal_stds`` (the nominal runs many at once, the fused loop) against ``nominal_std``
    run by run on Drake: the scenario's own gains and a design, DOB modes, the same STDs exactly."""
    from ropeclean_drake.control.designs import controller_overrides
    from ropeclean_drake.montecarlo.tune import nominal_std, nominal_stds
    design = controller_overrides("robust")
    calls = [(str(short_scenario), "ftic+dob", "linear", None), (str(short_scenario), "ftic+dob+smc", "linear", design)]
    batched = nominal_stds(calls)
    assert batched == [nominal_std(*c) for c in calls] and batched[0] != batched[1]
    assert nominal_std.batched is nominal_stds


def test_the_tuner_refuses_a_bad_budget(capsys):
    from ropeclean_drake.cli import main
    from ropeclean_drake.montecarlo.tune import tune
    with pytest.raises(ConfigError, match="budget"):
        tune(budget=0)
    with pytest.raises(ConfigError, match="cannot exceed the screen"):
        tune(budget=20, screen=10)
    with pytest.raises(ConfigError, match="stress draws"):
        tune(stress=201, screen_draws=200)
    with pytest.raises(ConfigError, match="stress"):
        tune(stress=-1)
    with pytest.raises(ConfigError, match="engine must be one of"):
        tune(engine="fast")
    assert main(["tune", "--budget", "0", "--out", "x.yaml"]) == 2
    assert "--budget" in capsys.readouterr().err


def test_analyse_prints_the_certificates_of_a_design(tmp_path, capsys):
    from ropeclean_drake.cli import main
    assert main(["analyse", "--gains", "thesis-tuned", "--cutoff", "1.3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Certificates over the band" in out and "certified: no" in out
    assert "loop stable with every plant of the band: 25 of 27" in out


def test_analyse_certifies_each_brush_stage_of_the_robust_design(tmp_path, capsys):
    from ropeclean_drake.cli import main
    from ropeclean_drake.control.designs import controller_overrides
    stage = controller_overrides("robust")["brush_schedule"][0]
    rpm = stage["above_rpm"]
    assert main(["analyse", "--gains", "robust", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    stages = [block for block in out.split("\nCertificates over the band")[1:]]
    assert [block.split(",")[1].strip() for block in stages] == [f"brush 0-{rpm:g} rpm", f"brush {rpm:g}-inf rpm"]
    assert all("certified: yes" in block for block in stages)
    assert f"DOB binomial {stage['dob']['cutoff_hz']:g} Hz" in stages[1]
    assert f"{rpm:3.0f}-300 rpm ftic+dob+smc" in out and "over the plant band (4.23): certified" in out


def test_the_tune_commands_defaults_are_the_modules():
    """The CLI writes its defaults out (its imports stay lazy so that --help is fast): pinned here."""
    import argparse

    from ropeclean_drake.cli import build_parser
    from ropeclean_drake.montecarlo.screen import SCREEN_DRAWS
    from ropeclean_drake.montecarlo.stage_search import STAGE_DRAWS, STAGE_TRIALS
    from ropeclean_drake.montecarlo.tune import STRESS
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    args = sub.choices["tune"].parse_args(["--out", "x.yaml"])
    assert (args.stress, args.screen_draws) == (STRESS, SCREEN_DRAWS)
    assert (args.stage_trials, args.stage_draws) == (STAGE_TRIALS, STAGE_DRAWS)
    import inspect
    from ropeclean_drake.montecarlo.tune import tune
    assert inspect.signature(tune).parameters["stage_draws"].default == STAGE_DRAWS


def test_the_comparison_table_gains_the_robust_columns_only_when_asked():
    from types import SimpleNamespace

    from ropeclean_drake import report
    scenarios = {"sim_step_30mm": load_scenario("sim_step_30mm")}
    metrics = {"max_min": 4.0, "std": 1.0, "settling_time": 0.1, "steady_state_error": 0.0}
    ours = {("sim_step_30mm", m): SimpleNamespace(plant="linear", metrics=metrics, wall_time=1.0)
            for m in ("ftic", "ftic+dob", "ftic+dob+smc")}
    robust = {("sim_step_30mm", "ftic+dob"): SimpleNamespace(plant="linear", metrics={**metrics, "std": 0.4},
                                                             wall_time=1.0)}
    plain = report.comparison_rows(ours, scenarios)
    assert "robust_std" not in plain[0] and "STD robust" not in report.format_table(plain)
    rows = report.comparison_rows(ours, scenarios, robust)
    by_mode = {r["mode"]: r for r in rows}
    assert by_mode["ftic+dob"]["robust_std"] == 0.4 and np.isnan(by_mode["ftic+dob+smc"]["robust_std"])
    table = report.format_table(rows)
    assert "STD robust" in table and "0.40" in table.splitlines()[2]


def test_tune_warns_of_a_design_worse_than_its_base_and_says_what_was_verified(tmp_path):
    """A result 3.3x worse than thesis-tuned and not verified (--verify-plant none): warned on the
    console's lines and at the head of the YAML, whose header does not claim a verification."""
    from ropeclean_drake.montecarlo.tune import tune_warnings, write_design
    cert = {"lambda_hurwitz": True, "band_plants": 27, "min_gain_margin_db": 8.0, "min_phase_margin_deg": 60.0,
            "wt_inf": 0.8, "nut_speed": 0.05}
    case = ("sim_sine_0.1hz_30mm", "ftic+dob")
    result = {"certificates": cert, "objective": 3.3, "scenarios": [case[0]], "draws": 4, "stress": 0, "seed": 1,
              "plant": "linear", "trials": [{"feasible": True, "simulated": True}], "screen_draws": 10, "screen": 3.0,
              "p95": {case: 2.7}, "baseline_p95": {case: 0.82}, "nominal": {case: (2.0, 1.0)}, "nominal_excess": 0.98,
              "verified": {}, "verified_ok": None, "verify_plant": None,
              "design": {"gains": "thesis-tuned", "dob": {"cutoff_hz": 1.3}}}
    warnings = tune_warnings(result)
    assert any("worse than thesis-tuned" in w and "3.30x" in w for w in warnings)
    assert any("worse nominally" in w for w in warnings) and any("not verified" in w for w in warnings)
    path = tmp_path / "mine.yaml"
    write_design(result, path)
    head = path.read_text().splitlines()
    assert head[0].startswith("# WARNING: the design is worse than thesis-tuned")
    assert not any("verification passed" in line for line in head)
    good = dict(result, objective=0.6, nominal_excess=-0.1, verify_plant="multibody", verified_ok=True)
    assert tune_warnings(good) == []
