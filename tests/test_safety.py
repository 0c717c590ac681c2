"""The safety supervisor on the simulated stations: obstacle, operator switch, bad samples."""

import math

import numpy as np
import pytest

from ropeclean_drake.physics import kinematics
from ropeclean_drake.safety import RETRACT, RUN, SafetyConfig, SafetySupervisor, limit_command
from ropeclean_drake.scenarios import load_scenario, run_scenario
from ropeclean_drake.station import Status


def switches(result):
    t, mode = result.extras["safety_mode"]
    changes = np.where(np.diff(mode[:, 0]) != 0)[0]
    return [(float(t[i + 1]), float(mode[i + 1, 0])) for i in changes]


@pytest.mark.parametrize("plant", ["linear", "multibody"])
def test_obstacle_retracts_and_resumes(plant):
    """A 60 mm bump on the wall for 1.5 s: retract at once, wait until the way back is clear,
    return, release the controller, and track 30 N again."""
    r = run_scenario("sim_obstacle_retract", "ftic+dob", plant, supervised=True)
    events = switches(r)
    assert events[0][1] == RETRACT and 2.0 < events[0][0] < 2.02          # detected within 20 ms
    assert events[-1][1] == RUN and events[-1][0] < 6.0                   # resumed after the bump
    t_reason, reason = r.extras["safety_reason"]
    assert int(reason.max()) & (Status.OVERLOAD | Status.OBSTACLE)
    late = r.t > 8.0
    assert np.allclose(r.force[late], 30.0, atol=0.5)
    pose = [kinematics.forward(kinematics.Geometry.default(), *q)[0] for q in r.command[::200]]
    assert min(pose) == pytest.approx(kinematics.Geometry.default().x1_min, abs=2e-3)  # retracted fully


def test_operator_off_retracts_and_on_ramps_back():
    """Switched off at 2 s, on at 4 s: retract, stay off the wall, ramp back, track again by 12-14 s."""
    import dataclasses
    scenario = dataclasses.replace(load_scenario("sim_sine_0.1hz_30mm"), duration=14.0)
    r = run_scenario(scenario, "ftic+dob", "multibody", supervised=True,
                     operator_schedule=[(2.0, 0.0), (4.0, 1.0)], station_overrides={})
    events = switches(r)
    assert events[0] == (pytest.approx(2.0, abs=0.005), RETRACT)
    t_reason, reason = r.extras["safety_reason"]
    assert int(reason[(t_reason > 2.1) & (t_reason < 3.9)].min()) & Status.OPERATOR_OFF
    off = (r.t > 3.0) & (r.t < 4.0)
    assert np.all(r.force[off] < 1.0)                        # off the wall while switched off
    assert events[-1][1] == RUN and events[-1][0] < 6.5
    resumed = r.t > 12.0
    assert np.max(np.abs(r.force[resumed] - 30.0)) < 10.0    # tracking again (the 0.1 Hz wall moves on)


def test_supervisor_retracts_on_a_nan_sample_and_clamps_commands():
    geom = kinematics.Geometry.default()
    q0 = kinematics.inverse(geom, 0.275, 0.0)
    sup = SafetySupervisor(geom, SafetyConfig(), 1e-3, q0)
    assert sup.causes([math.nan, 30.0], [0.14] * 4, 0, 1.0) & Status.NONFINITE
    assert sup.causes([61.0, 30.0], [0.14] * 4, 0, 1.0) & Status.OVERLOAD        # 2 x 30 N
    assert sup.causes([-80.0, 30.0], [0.14] * 4, 0, 1.0) == 0                     # a brush cannot pull
    assert sup.causes([30.0, 30.0], [0.105, math.nan, 0.14, 0.14], 0, 1.0) & Status.OBSTACLE
    assert sup.causes([30.0, 30.0], [0.14] * 4, int(Status.COMMUNICATION), 1.0) & Status.COMMUNICATION
    assert sup.causes([30.0, 30.0], [0.14] * 4, int(Status.LIMIT), 1.0) == 0      # a clamp is not a cause
    state, step = [0.0] * 4 + list(q0) * 2, [0.0] * 4 + [q0[0] + 1.0, float("nan")] + [0.0] * 2
    limit_command(state, sup.parameters, step)
    assert step[4] - q0[0] == pytest.approx(SafetyConfig().max_nut_speed * 1e-3)
    assert step[5] == q0[1]
    assert SafetyConfig(force_reference=150.0).force_limit == 196.0               # never above capacity


def test_simulate_records_meshcat_html(tmp_path, capsys):
    from ropeclean_drake.cli import main
    html = tmp_path / "run.html"
    assert main(["simulate", "sim_obstacle_retract", "--mode", "ftic", "--supervised", "--html", str(html),
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "took over from 2.0" in out and "localhost" in out
    assert html.stat().st_size > 100000 and b"meshcat" in html.read_bytes()[:200000].lower()


def test_supervised_controller_gets_the_supervisors_speed_limit():
    """Under the supervisor the controller's nut-speed limit is the supervisor's (its clamp would
    otherwise wind the controller up unseen); a controller limit above it is refused."""
    from ropeclean_drake.config import ConfigError
    from ropeclean_drake.safety import SafetyConfig
    from ropeclean_drake.scenarios.runner import speed_limit_under
    safety = SafetyConfig(force_reference=30.0)
    assert speed_limit_under(None, {"max_nut_speed": 0.5}) == {}
    assert speed_limit_under(safety) == {"max_nut_speed": safety.max_nut_speed}
    assert speed_limit_under(safety, {"max_nut_speed": 0.05}) == {"max_nut_speed": safety.max_nut_speed}
    with pytest.raises(ConfigError, match="wind the controller up"):
        run_scenario("sim_sine_0.1hz_30mm", "ftic+dob", "linear", supervised=True,
                     controller_overrides={"max_nut_speed": 2 * safety.max_nut_speed})
