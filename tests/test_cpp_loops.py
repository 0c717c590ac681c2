"""Issue 12: a simulated closed loop evaluates in C++ at the control rate, and runs in threads."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from ropeclean_drake.control import ControllerConfig, make_controller
from ropeclean_drake.scenarios import load_scenario, run_scenario, run_scenarios
from ropeclean_drake.scenarios.run import closed_loop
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
