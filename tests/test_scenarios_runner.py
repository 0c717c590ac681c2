"""Issue 12: a simulated closed loop evaluates in C++ at the control rate, and runs in threads."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from ropeclean_drake.control import ControllerConfig, make_controller
from ropeclean_drake.scenarios import load_scenario, run_scenario, run_scenarios
from ropeclean_drake.scenarios.runner import closed_loop
from ropeclean_drake.station import StationConfig, make_station


def leaves(system):
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            yield from leaves(sub)
    else:
        yield system


def python_systems_at_run_time(diagram):
    """Leaf systems defined in Python, except the controller's operating-point latch, which has no
    periodic event and only state outputs: its Python runs once, at initialisation."""
    out = []
    for leaf in leaves(diagram):
        if type(leaf).__module__.startswith("pydrake"):
            continue
        if type(leaf).__name__ == "OperatingPoint" and leaf.GetUniquePeriodicDiscreteUpdateAttribute() is None:
            continue
        out.append(leaf.get_name())
    return out


@pytest.mark.parametrize("plant", ["multibody", "linear"])
@pytest.mark.parametrize("mode", ["ftic", "ftic+dob", "ftic+dob+smc"])
def test_simulated_closed_loop_has_no_python_at_the_control_rate(plant, mode):
    scenario = load_scenario("sim_sine_0.4hz_30mm_brush")
    config = StationConfig(kind=plant)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(config))
    controller = builder.AddNamedSystem("controller", make_controller(ControllerConfig(mode=mode)))
    closed_loop(builder, station, controller, scenario, config)
    diagram = builder.Build()
    assert python_systems_at_run_time(diagram) == []
    names = [type(leaf).__name__ for leaf in leaves(diagram)]
    assert "OperatingPoint" in names and "RandomSource" not in names
    Simulator(diagram).AdvanceTo(0.05)


def test_two_closed_loops_run_in_two_threads_with_the_serial_results():
    jobs = [("sim_step_30mm", "ftic+dob+smc", "linear"), ("sim_sine_0.4hz_30mm", "ftic+dob", "linear")]
    serial = run_scenarios(jobs)
    threaded = run_scenarios(jobs, threads=2)
    for a, b in zip(serial, threaded):
        assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    with pytest.raises(ValueError, match="threads must be >= 1"):
        run_scenarios(jobs, threads=0)


def test_load_cell_noise_is_reproducible_by_seed():
    a = run_scenario("sim_sine_0.1hz_30mm", "ftic", "linear")
    b = run_scenario("sim_sine_0.1hz_30mm", "ftic", "linear")
    c = run_scenario("sim_sine_0.1hz_30mm", "ftic", "linear", station_overrides={"noise_seed": 1})
    assert np.array_equal(a.force_measured, b.force_measured)
    assert not np.array_equal(a.force_measured, c.force_measured)
    lags = [np.std(a.force_measured[lag:] - a.force[:len(a.force) - lag]) for lag in (0, 1, 2)]
    assert min(lags) == pytest.approx(StationConfig().load_cell.noise_std, rel=0.05)


def test_position_stage_reaches_the_clamped_pose_by_inverse_kinematics():
    """The position stage's first two systems (the clamped pose, then its inverse kinematics, kept
    apart so that the pose is evaluated once a step) give the nuts of ``kinematics.inverse`` at the
    pose the limits allow, and flag a clamp."""
    import math

    from ropeclean_drake.physics import kinematics
    from ropeclean_drake.control.builder import position_systems
    from ropeclean_drake.control.signals import TARGET_ROWS
    from ropeclean_drake.physics.kinematics import Geometry

    geom = Geometry.default()
    config = ControllerConfig(mode="ftic")
    pose_system, ik_system, _ = position_systems(config, geom, with_dob=False)
    x0 = (0.275, 0.0)
    h0 = kinematics.ends_from_pose(geom, *x0)
    pose_context, ik_context = pose_system.CreateDefaultContext(), ik_system.CreateDefaultContext()
    for correction, clamped in (([0.004, -0.003], 0.0), ([0.012, 0.012], 0.0), ([0.5, 0.5], 1.0),
                                ([0.02, -0.02], None)):
        pose_system.get_input_port().FixValue(pose_context, np.r_[correction, x0, h0])
        rows = pose_system.get_output_port().Eval(pose_context)
        ik_system.get_input_port().FixValue(ik_context, rows)
        out = ik_system.get_output_port().Eval(ik_context)
        x1, sin_x2 = out[TARGET_ROWS["x1"]][0], out[TARGET_ROWS["sin_x2"]][0]
        h1, h2 = h0[0] + correction[0], h0[1] + correction[1]
        assert x1 == pytest.approx(min(max(0.5 * (h1 + h2), geom.x1_min), geom.x1_max), abs=1e-12)
        assert abs(sin_x2) <= math.sin(geom.x2_max) + 1e-12
        if clamped is not None:
            assert out[TARGET_ROWS["clamped"]][0] == clamped
        np.testing.assert_allclose(out[TARGET_ROWS["target"]], kinematics.inverse(geom, x1, math.asin(sin_x2)),
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(out[TARGET_ROWS["correction"]], correction)


def test_replay_floor_does_the_loops_own_physics(monkeypatch):
    """The speed benchmarks' multibody reference (``benchmarks/speed_common.replay_floor``): the bare
    plant and drive servo fed a closed loop's recorded nut commands and wall actuation end in the
    loop's plant state, to the bit."""
    import pathlib

    monkeypatch.syspath_prepend(str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
    from speed_common import plant_inputs, replay_floor

    from ropeclean_drake.scenarios import scenario_loop

    duration = 0.5
    loop = scenario_loop("sim_sine_0.4hz_30mm", "ftic+dob", "multibody")
    times, commands, wall = plant_inputs(loop.diagram, loop.station, duration)
    assert len(times) == round(duration / loop.station_config.control_period) + 1
    loop_sim = Simulator(loop.diagram)
    loop_sim.AdvanceTo(duration)
    floor = replay_floor(loop.station_config, times, commands, wall)
    floor_sim = Simulator(floor)
    floor_sim.AdvanceTo(duration)
    plant = loop.station.GetSubsystemByName("plant")
    floor_plant = next(s for s in floor.GetSystems() if s.get_name() == "plant")
    expected = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(loop_sim.get_context()))
    got = floor_plant.GetPositionsAndVelocities(floor_plant.GetMyContextFromRoot(floor_sim.get_context()))
    assert np.abs(expected).max() > 0.1
    np.testing.assert_array_equal(got, expected)


def test_the_steady_window_is_whole_periods_after_the_transient():
    """The steady state of a wall of sines: the last whole periods of the slowest sine after its start
    plus the longer of 5 s and one period; none for a step, a stopped sine or too short a run."""
    from ropeclean_drake.analysis.metrics import steady_window
    from ropeclean_drake.physics.disturbances import DisturbanceComponent as C
    from ropeclean_drake.scenarios import load_scenario
    windows = {n: steady_window(load_scenario(n).wall, load_scenario(n).duration)
               for n in ("sim_sine_0.1hz_30mm", "sim_sine_0.4hz_30mm", "sim_step_30mm")}
    assert windows == {"sim_sine_0.1hz_30mm": (11.0, 21.0), "sim_sine_0.4hz_30mm": (6.0, 11.0), "sim_step_30mm": None}
    assert steady_window([C(kind="sine", amplitude=0.01, frequency=0.4, start=1.0, stop=5.0)], 11.0) is None
    assert steady_window([C(kind="sine", amplitude=0.01, frequency=0.1, start=1.0)], 15.0) is None
    step = run_scenario("sim_step_30mm", "ftic", "linear").metrics   # no steady state: no such key
    assert "std" in step and not any(key.endswith(("_steady", "_steady_left", "_steady_right")) for key in step)
