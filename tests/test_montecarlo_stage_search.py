"""The tuner's brush-stage search (``montecarlo.stage_search``)."""

import numpy as np
import pytest

from ropeclean_drake.config import ConfigError

SHORT_BRUSHED = """
name: short_brush
duration: 2.0
window: [1.0, 2.0]
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.02, frequency: 0.4, start: 1.0}
"""


def test_the_weighted_percentile_is_numpys_with_equal_weights_and_follows_the_weights():
    from ropeclean_drake.montecarlo.stage_search import weighted_percentile
    rng = np.random.default_rng(3)
    for n in (1, 7, 36, 101):
        x = rng.normal(size=n)
        for q in (50, 90, 95):
            assert weighted_percentile(x, np.ones(n), q) == np.percentile(x, q, method="inverted_cdf")
    # nine light values below one that carries 6 % of the weight: p95 is that one, p93 is not
    values, weights = [1.0] * 9 + [30.0], [0.94 / 9] * 9 + [0.06]
    assert weighted_percentile(values, weights, 95) == 30.0 and weighted_percentile(values, weights, 93) == 1.0
    assert weighted_percentile([1.0, np.inf], [0.5, 0.5], 95) == np.inf   # a failed run reached: inf
    assert weighted_percentile([1.0, np.nan], [0.97, 0.03], 95) == 1.0    # not reached: the number
    for bad in (([1.0, 2.0], [1.0]), ([1.0], [-1.0]), ([], [])):
        with pytest.raises(ValueError):
            weighted_percentile(*bad, 95)


def test_the_stratified_sample_weighs_the_harshest_draws_by_their_share_of_the_pool():
    from ropeclean_drake.montecarlo.distributions import load_distributions
    from ropeclean_drake.montecarlo.stage_search import stratified_sample
    from ropeclean_drake.montecarlo.sample import brush_severity, scenario_draws
    dist, scenario = load_distributions("default"), "sim_sine_0.4hz_30mm_brush"
    (draws, weights), = stratified_sample(dist, 7, 30, 5, 50, [scenario]).values()
    pool = sorted((brush_severity(d, True) for d in scenario_draws(dist, 8, 50, [scenario])[scenario]), reverse=True)
    severity = [brush_severity(d, True) for d in draws]
    assert severity[:5] == pool[:5] and weights[:5] == [1 / 50] * 5
    assert all(s < pool[4] for s in severity[5:]) and 25 <= len(draws) - 5 <= 30
    assert sum(weights) == pytest.approx(1.0) and len(set(weights[5:])) == 1


@pytest.mark.slow
def test_the_stage_search_runs_only_certified_stages_above_the_thesis_brush_and_its_reuse_is_exact(tmp_path, dask_cluster):
    """A candidate reuses the base design's rows at or below its speed; here the chosen candidate's
    scores are recomputed from every draw simulated afresh, on both stations, and agree to the last
    digit. The base's own stage is the first candidate, and the best two by the objective are scored
    again on the multibody station; the one with the lower of the larger of its two objectives is chosen."""
    client = dask_cluster
    from ropeclean_drake.config import load_dataclass
    from ropeclean_drake.control import ControllerConfig
    from ropeclean_drake.control.designs import controller_overrides
    from ropeclean_drake.montecarlo.distributions import load_distributions
    from ropeclean_drake.montecarlo.tasks import gather
    from ropeclean_drake.montecarlo.stage_search import (TOP_RPM, case_scores, objective, search_stage,
                                                         stage_trial_rows, staged, stratified_sample)
    from ropeclean_drake.montecarlo.sample import supervised_calls

    scenario = tmp_path / "short_brush.yaml"
    scenario.write_text(SHORT_BRUSHED)
    base = controller_overrides("robust")
    found = search_stage(client, base, seed=1, trials=3, draws=2, stress=1, pool=12, scenarios=[str(scenario)],
                         progress=False, verify_plant="multibody", verify_top=2)
    assert len(found["trials"]) == 3 and found["rpm_range"] == (100.0, TOP_RPM)
    for t in found["trials"]:
        assert 100.0 < t["stage"]["above_rpm"] <= TOP_RPM
        assert t["feasible"] == t["certificates"]["ok"] and (t["scores"] is not None) == t["feasible"]
    own, first = base["brush_schedule"][0], found["trials"][0]["stage"]
    assert first["above_rpm"] == own["above_rpm"] and first["dob"] == own["dob"]
    assert first["smc"]["boundary_layer"] == pytest.approx(own["smc"]["boundary_layer"], rel=1e-12)
    # the two best by the objective (the design without a stage among the candidates) were scored again
    ranked = sorted([found["unstaged"]["objective"]] + [t["objective"] for t in found["trials"] if t["feasible"]])
    assert [c["objective"] for c in found["verified"]] == ranked[:2] and found["verify_plant"] == "multibody"
    chosen = min(found["verified"], key=lambda c: max(c["objective"], c["verified_objective"]))
    assert found["stage"] == chosen["stage"] and found["objective"] == chosen["objective"]
    assert found["stage"] is not None   # on this sample a stage beats none
    sample = stratified_sample(load_distributions("default"), 1, 2, 1, 12, [str(scenario)])
    full = {s: d for s, (d, _) in sample.items()}
    fresh = gather(client, supervised_calls(found["design"], full, "linear", [str(scenario)])
                   + supervised_calls(found["design"], full, "multibody", [str(scenario)]))
    half = len(fresh) // 2
    assert case_scores(fresh[:half], sample) == found["scores"]
    assert case_scores(fresh[half:], sample) == chosen["verified_scores"]
    assert objective(chosen["verified_scores"], found["baseline"]) == chosen["verified_objective"]
    rows = stage_trial_rows(found)   # the CLI's FILE.stage_trials.csv
    assert len(rows) == 3 and len({tuple(r) for r in rows}) == 1 and f"{scenario}_ftic+dob+smc_p50" in rows[0]
    assert min(r["objective"] for r in rows) == min(ranked)
    assert sum(r["verified_objective"] == r["verified_objective"] for r in rows) \
        == sum(c["stage"] is not None for c in found["verified"])   # nan where not scored again
    config = load_dataclass(ControllerConfig, found["design"], "design")
    assert [s.above_rpm for s in config.brush_schedule] == [found["stage"]["above_rpm"]]
    assert staged(found["design"], None) == staged(base, None)   # the base's own settings are untouched


def test_the_stage_objective_prices_the_median_beside_the_p95():
    from ropeclean_drake.montecarlo.stage_search import CaseScore, objective
    baseline = {("s", "a"): CaseScore(80.0, 10.0, 9), ("s", "b"): CaseScore(40.0, 5.0, 3)}
    same_tail = {("s", "a"): CaseScore(12.0, 6.0, 1), ("s", "b"): CaseScore(12.0, 6.0, 1)}
    wider_bulk = {("s", "a"): CaseScore(12.0, 6.0, 1), ("s", "b"): CaseScore(12.0, 8.0, 1)}
    assert objective(same_tail, baseline) == pytest.approx(((12 + 6) / 160 + (12 + 6) / 80) / 2)
    assert objective(wider_bulk, baseline) > objective(same_tail, baseline)   # same p95, a worse median
    assert objective({k: CaseScore(np.inf, 1.0, 0) for k in baseline}, baseline) == 1e3


def test_the_stage_search_and_tune_refuse_what_cannot_be_staged(short_scenario, capsys):
    from ropeclean_drake.cli import main
    from ropeclean_drake.montecarlo.stage_search import search_stage
    from ropeclean_drake.montecarlo.tune import tune
    with pytest.raises(ConfigError, match="with a brush"):
        tune(stage_trials=2, scenarios=[str(short_scenario)])
    with pytest.raises(ConfigError, match="stage trials"):
        tune(stage_trials=-1)
    with pytest.raises(ConfigError, match="fewer than the pool"):
        search_stage(None, {}, stress=20, pool=20)
    with pytest.raises(ConfigError, match="with a brush"):
        search_stage(None, {}, scenarios=[str(short_scenario)])
    assert main(["tune", "--base", "thesis-tuned", "--out", "x.yaml"]) == 2
    assert "gains, dob and smc" in capsys.readouterr().err
    assert main(["tune", "--base", "robust", "--stage-trials", "0", "--out", "x.yaml"]) == 2
    assert "--stage-trials" in capsys.readouterr().err


@pytest.mark.slow
def test_tune_with_a_stage_step_writes_the_stage_it_found(tmp_path, dask_cluster):
    """The whole tuner with its fifth step on a short brushed scenario: the written YAML carries the
    stage found (or none, when none beat the design without one), with the search in its comments,
    and loads."""
    client = dask_cluster
    import yaml

    from ropeclean_drake.config import load_dataclass
    from ropeclean_drake.control import ControllerConfig
    from ropeclean_drake.montecarlo.tune import tune, write_design

    scenario = tmp_path / "short_brush.yaml"
    scenario.write_text(SHORT_BRUSHED)
    result = tune(budget=1, seed=3, draws=1, client=client, progress=False, scenarios=[str(scenario)],
                  nominal_scenarios=[str(scenario)], verify_plant=None, screen=8, screen_draws=12, stress=1,
                  stage_trials=2, stage_draws=3)
    found = result["stage_search"]
    assert len(found["trials"]) == 2
    path = tmp_path / "tuned.yaml"
    write_design(result, path)
    text = path.read_text()
    assert "# brush stage: ropeclean tune's stage search" in text
    written = yaml.safe_load(text)
    assert written.get("brush_schedule", [None])[0] == found["stage"]
    config = load_dataclass(ControllerConfig, written, "design")
    assert len(config.brush_schedule) == (found["stage"] is not None)


def test_the_resampling_example_ranks_a_uniformly_better_design_first_every_time(tmp_path, capsys):
    """``examples/stage_objective_resampling.py`` on two made-up runs of the same 60 draws, B 1 N
    worse than A on every draw: A is ranked first in every resample, by both statistics; runs of
    different draws are refused."""
    import csv

    rng = np.random.default_rng(5)
    fields = ["mode", "index", "std", "error", "ke_scale", "brush_amplitude_scale", "brush_rpm"]
    draws = [{"ke_scale": rng.uniform(0.5, 1.5), "brush_amplitude_scale": rng.uniform(0.5, 1.5),
              "brush_rpm": rng.uniform(100, 300)} for _ in range(60)]
    for name, offset, n in (("a", 0.0, 60), ("b", 1.0, 60), ("c", 0.0, 50)):
        with open(tmp_path / f"{name}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fields)
            w.writeheader()
            for mode in ("ftic+dob", "ftic+dob+smc"):
                for i, d in enumerate(draws[:n]):
                    std = 5.0 + 10.0 * d["ke_scale"] * d["brush_amplitude_scale"] * d["brush_rpm"] / 300 + offset
                    w.writerow({"mode": mode, "index": i, "std": std, "error": "", **d})
    from conftest import example
    module = example("stage_objective_resampling")
    args = ["--scale", "80", "70", "--pool", "40", "--stress", "4", "--draws", "16", "--resamples", "20"]
    module.main([str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), *args])
    out = capsys.readouterr().out
    assert "A ranked below B in 100 % by (p50 + p95) / 2 (the objective), 100 % by p95 alone" in out
    with pytest.raises(SystemExit, match="same draws"):
        module.main([str(tmp_path / "a.csv"), str(tmp_path / "c.csv"), *args])
