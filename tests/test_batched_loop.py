"""The batched engine (``montecarlo.batched_loop``) against the Drake loop, draw by draw: the same
rows, the supervisor's status step for step, and a changed law moving both engines alike."""

import dataclasses

import numpy as np
import pytest

from ropeclean_drake.config import ConfigError
from ropeclean_drake.control import builder
from ropeclean_drake.montecarlo import tasks
from ropeclean_drake.montecarlo.batched_loop import BatchedLoop, batchable
from ropeclean_drake.montecarlo.compiled import supervise_many
from ropeclean_drake.montecarlo.distributions import draw, load_distributions
from ropeclean_drake.physics import kinematics
from ropeclean_drake.safety import RETRACT, RETURN, RUN, SafetyConfig, SafetySupervisor
from ropeclean_drake.scenarios import load_scenario, run_config, run_scenario
from ropeclean_drake.status import Status

SHORT_BRUSH = """
name: short_brush
duration: 3.0
window: [1.0, 3.0]
brush: general
brush_rpm: 200
wall:
  - {kind: sine, amplitude: 0.03, frequency: 0.4, start: 1.0}
"""


@pytest.fixture
def short_brush(tmp_path):
    """3 s of a 30 mm, 0.4 Hz wall from 1 s and a general brush: in the SMC mode two of the 16
    draws below are taken over (overload), so the supervisor's every mode runs."""
    path = tmp_path / "short_brush.yaml"
    path.write_text(SHORT_BRUSH)
    return str(path)


def drawn_runs(scenario, mode, count, seed=3, supervised=True):
    """(draws, their RunConfigs) as the Monte-Carlo makes them."""
    sc = load_scenario(scenario)
    draws = [draw(load_distributions("default"), seed, i, sc.brush) for i in range(count)]
    runs = []
    for params in draws:
        drawn, station = tasks.run_arguments(sc, params, "linear")
        runs.append(run_config(drawn, mode, "linear", {"allow_unstable_gains": True}, station, supervised))
    return draws, runs


@pytest.mark.parametrize("mode", builder.MODES)
def test_every_draw_of_every_mode_equals_the_drake_loop_and_its_supervisor_step_for_step(short_brush, mode):
    draws, runs = drawn_runs(short_brush, mode, 16)
    batch = BatchedLoop(runs).run(record=True)
    took_over = 0
    for n, run in enumerate(runs):
        drake = run_scenario(run)
        for key in ("std", "max_min"):
            assert batch.metrics[n][key] == pytest.approx(drake.metrics[key], rel=1e-9, abs=1e-12), (mode, n, key)
        _, mode_log = drake.extras["safety_mode"]
        _, reason_log = drake.extras["safety_reason"]
        assert np.array_equal(batch.log["safety_mode"][:, n], mode_log[:, 0]), (mode, n)
        assert np.array_equal(batch.log["safety_reason"][:, n], reason_log[:, 0]), (mode, n)
        assert bool(batch.took_over[n]) == bool(np.any(mode_log > 0))
        assert np.allclose(batch.log["force"][:, n], drake.force, rtol=0, atol=1e-9)
        took_over += bool(batch.took_over[n])
    if mode == "ftic+dob+smc":   # the supervisor's takeover, retract and return ran, and agreed
        assert took_over >= 1


@pytest.mark.parametrize("supervised", [True, False])
def test_a_changed_law_moves_both_engines_alike(short_brush, monkeypatch, supervised):
    """FTIC's law doubled in the one place both engines take it from: the two runs move together,
    supervised and not (the fused loop, with and without the supervisor)."""
    _, runs = drawn_runs(short_brush, "ftic+dob", 1, supervised=supervised)
    before = BatchedLoop(runs).run().metrics[0]["std"]
    law = builder.ftic_law

    def doubled(x, error, shortfall, gains, period):
        nxt, out = law(x, error, shortfall, gains, period)
        return nxt, out * 2.0
    monkeypatch.setattr(builder, "ftic_law", doubled)
    batched, drake = BatchedLoop(runs).run().metrics[0]["std"], run_scenario(runs[0]).metrics["std"]
    assert abs(batched - before) > 0.05 * before           # the change shows ...
    assert batched == pytest.approx(drake, rel=1e-9)       # ... in both engines alike


@pytest.mark.parametrize("mode, supervised", [(m, False) for m in builder.MODES] + [("ftic+dob+smc", True)])
def test_draws_of_different_scenarios_run_compiled_to_the_bit_of_drake(short_brush, short_scenario, mode, supervised):
    """The fused loop (``montecarlo.fused``): draws of a 3 s brushed wall and of a 3 s plain sine cut
    to 2 s, in one batch; every step's true and measured force equal Drake's, to the bit, and
    under the supervisor its mode at every step."""
    _, brushed = drawn_runs(short_brush, mode, 2, supervised=supervised)
    _, plain = drawn_runs(str(short_scenario), mode, 2, seed=5, supervised=supervised)
    plain[1] = dataclasses.replace(plain[1], scenario=dataclasses.replace(plain[1].scenario, duration=2.0,
                                                                          window=(1.0, 2.0)))
    runs = brushed + plain
    batch = BatchedLoop(runs).run(record=True)
    for n, run in enumerate(runs):
        drake = run_scenario(run)
        k = len(drake.t)
        assert np.array_equal(batch.log["force"][:k, n], drake.force), (mode, n)
        assert np.array_equal(batch.log["force_measured"][:k, n], drake.force_measured), (mode, n)
        assert np.isnan(batch.log["force"][k:, n]).all()   # past a shorter draw's end
        assert batch.metrics[n]["std"] == drake.metrics["std"]
        if supervised:
            assert np.array_equal(batch.log["safety_mode"][:k, n], drake.extras["safety_mode"][1][:, 0]), n
    assert len(batch.log["force"]) == 3001 and (supervised or not batch.took_over.any())


def test_the_supervisor_of_many_draws_follows_the_rules_of_one(geom):
    """The supervisor's rules compiled (``compiled.supervise_many``, the fused loop's) against its
    ``Update`` on random states in every mode and random inputs: causes of every kind, NaN forces,
    readings and nut positions, timers at their thresholds, obstacles on the way back."""
    config = SafetyConfig(force_reference=50.0)
    supervisor = SafetySupervisor(geom, config, 1e-3, (0.3, 0.3))
    context = supervisor.CreateDefaultContext()
    rng = np.random.default_rng(4)
    n = 400
    x = np.vstack([rng.choice([RUN, RETRACT, RETURN], n), rng.choice([0.0, 8.0, 4.0, 1.0], n),
                   rng.choice([0.0, 0.4995, 0.5], n), rng.choice([0.0, 0.5, 0.9995, 1.0], n),
                   0.3 + rng.normal(0, 0.02, (2, n)), 0.3 + rng.normal(0, 0.02, (2, n))])
    x[6:8, ::5] = x[4:6, ::5]   # some at the held pose: they may release
    inputs = {"controller_command": 0.3 + rng.normal(0, 0.05, (2, n)), "position_measured": 0.3 + rng.normal(0, 0.02, (2, n)),
              "force_measured": rng.choice([50.0, 120.0, np.nan], (2, n), p=[0.8, 0.15, 0.05]),
              "ir": rng.choice([0.2, 0.105, np.nan], (4, n), p=[0.85, 0.1, 0.05]),
              "station_status": rng.choice([0.0, float(Status.DRIVE_FAULT), float(Status.LIMIT)], (1, n), p=[0.9, 0.05, 0.05]),
              "operator_on": rng.choice([1.0, 0.0], (1, n), p=[0.9, 0.1])}
    inputs["position_measured"][:, ::37] = np.nan   # no pose of the unit: the way back counts as blocked
    many, decided = supervise_many(x, *inputs.values(), supervisor.parameters)
    assert decided.all()
    for k in range(n):
        context.SetDiscreteState(x[:, k])
        for name, value in inputs.items():
            supervisor.GetInputPort(name).FixValue(context, value[:, k])
        one = supervisor.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
        assert np.array_equal(many[:, k], one), (k, x[:, k], many[:, k], one)
    assert len(set(many[0])) == 3   # every mode reached


def test_where_the_forward_kinematics_needs_its_bracket_the_compiled_supervisor_is_undecided(geom):
    """Retracting without a cause, the supervisor asks for the pads at the held nuts: where Newton's
    method wanders there and ``kinematics.forward`` falls back to Brent's bracket (Python), the
    compiled step says undecided (the batched engine then leaves the draw to Drake) instead of a
    verdict of its own."""
    supervisor = SafetySupervisor(geom, SafetyConfig(force_reference=50.0), 1e-3, (0.4, 0.4))
    held = (0.6050122181469579, 0.2797720534707583)   # found by a search: Newton wanders, the bracket solves
    assert np.isnan(kinematics.newton_x2(geom.b, geom.l, *held, 2.0)) and np.isfinite(kinematics.forward(geom, *held)).all()
    x = np.array([[RETRACT, 0.0, 0.1, 0.0, 0.4, 0.4, *held], [RETRACT, 0.0, 0.1, 0.0, 0.4, 0.4, 0.41, 0.41]]).T
    inputs = [np.full((2, 2), 0.4), np.full((2, 2), 0.4), np.full((2, 2), 50.0), np.full((4, 2), 0.2),
              np.zeros((1, 2)), np.ones((1, 2))]
    _, decided = supervise_many(x, *inputs, supervisor.parameters)
    assert list(decided) == [False, True]
    assert supervisor.blocked([0.2] * 4, [0.4, 0.4], list(held)) in (True, False)   # Python decides, by the bracket


def test_what_the_batched_engine_does_not_run_is_refused_with_the_reason(short_scenario):
    _, (run,) = drawn_runs(str(short_scenario), "ftic", 1)
    assert batchable(run) == ""
    exact = dataclasses.replace(run, station=dataclasses.replace(
        run.station, linear=dataclasses.replace(run.station.linear, kinematics="exact")))
    assert "exact" in batchable(exact)
    multibody = dataclasses.replace(run, station=dataclasses.replace(run.station, kind="multibody"))
    assert "multibody" in batchable(multibody)
    with pytest.raises(ConfigError, match="use --engine drake"):
        BatchedLoop([exact])
    with pytest.raises(ConfigError, match="no draw"):
        BatchedLoop([])


def test_chunks_are_cut_by_draw_index_so_rows_do_not_depend_on_them(short_scenario, dask_cluster, monkeypatch):
    scenario = str(short_scenario)
    whole = tasks.run_montecarlo(scenario, ["ftic"], 5, seed=2, client=dask_cluster, progress=False)
    monkeypatch.setattr(tasks, "CHUNK_DRAWS", 2)
    cut = tasks.run_montecarlo(scenario, ["ftic"], 5, seed=2, client=dask_cluster, progress=False)
    drake = tasks.run_montecarlo(scenario, ["ftic"], 5, seed=2, client=dask_cluster, progress=False, engine="drake")
    for a, b, c in zip(whole, cut, drake):
        assert a["std"] == b["std"] and a["took_over"] == b["took_over"]
        assert a["std"] == pytest.approx(c["std"], rel=1e-9) and a["took_over"] == c["took_over"]
        assert a["takeover_reason"] == c["takeover_reason"] and a["stable"] == c["stable"]
    with pytest.raises(ConfigError, match="engine must be one of"):
        tasks.run_montecarlo(scenario, ["ftic"], 5, client=dask_cluster, engine="fast")


def test_the_cli_offers_the_engines_the_montecarlo_runs():
    from ropeclean_drake.cli import robust
    assert robust.ENGINES == tasks.ENGINES


@pytest.mark.parametrize("name", ["sim_sine_0.4hz_30mm", "sim_step_30mm", "exp_angle_3.5deg", "sim_climbing_log"])
def test_the_wall_is_read_as_drakes_trajectory_source_plays_it(name):
    """The batched engine interpolates the wall's samples itself (building Drake's trajectory cost
    20 ms a draw): the same values, to the bit, steps and logged data included."""
    from ropeclean_drake.montecarlo.batched_loop import _first_order_hold
    scenario = load_scenario(name)
    t = np.arange(int(round(scenario.duration / 1e-3)) + 1) * 1e-3
    wall = scenario.disturbance
    assert np.array_equal(_first_order_hold(*wall.samples(scenario.duration, 1e-3), t),
                          wall.trajectory(scenario.duration, 1e-3).vector_values(t).T)
