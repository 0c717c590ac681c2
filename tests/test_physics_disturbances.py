"""Disturbance sources of Sec. 5.1-5.3: values, Drake playback, logs and bad input."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ropeclean_drake.config import ConfigError
from ropeclean_drake.physics.disturbances import Disturbance, add_disturbance_source


def test_components_sum_on_their_channels():
    d = Disturbance.from_data([
        {"kind": "step", "amplitude": 0.03, "start": 1.0, "rise_time": 0.0},
        {"kind": "sine", "amplitude": 0.01, "frequency": 0.4, "start": 2.0},
        {"kind": "ramp", "rate": 0.002, "start": 0.5, "stop": 1.5},
        {"kind": "sine", "channel": "angle", "amplitude": math.radians(3.5), "frequency": 0.1},
    ])
    t = np.array([0.0, 0.75, 1.2, 2.625, 5.0])
    v = d.evaluate(t)
    assert v[0, 0] == 0.0
    assert v[1, 0] == pytest.approx(0.002 * 0.25)
    assert v[2, 0] == pytest.approx(0.03 + 0.002 * 0.7)
    assert v[3, 0] == pytest.approx(0.03 + 0.002 + 0.01 * math.sin(2 * math.pi * 0.4 * 0.625))
    assert v[4, 1] == pytest.approx(math.radians(3.5) * math.sin(2 * math.pi * 0.1 * 5.0))


def test_drake_source_plays_the_disturbance_with_a_sharp_step():
    d = Disturbance.from_data([{"kind": "step", "amplitude": 0.03, "start": 0.5, "rise_time": 0.0},
                               {"kind": "sine", "amplitude": 0.02, "frequency": 0.4}])
    builder = DiagramBuilder()
    port = add_disturbance_source(builder, d, 2.0)
    log = LogVectorOutput(port, builder, 1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(2.0)
    data = log.FindLog(sim.get_context())
    t = data.sample_times()
    assert np.allclose(data.data()[0], d.evaluate(t)[:, 0], atol=1e-6)
    i = np.searchsorted(t, 0.5)
    assert data.data()[0, i] - data.data()[0, i - 1] == pytest.approx(0.03, abs=1e-4)


def test_log_replay_and_its_errors(tmp_path):
    good = tmp_path / "log.csv"
    good.write_text("time,distance\n0,0.10\n1,0.12\n2,0.11\n")
    d = Disturbance.from_data([{"kind": "log", "file": str(good), "start": 1.0}])
    assert np.allclose(d.evaluate([0.0, 1.0, 1.5, 2.0, 9.0])[:, 0], [0.0, 0.0, 0.01, 0.02, 0.01])
    cases = {
        "missing column 'distance'": "time,dist\n0,1\n1,2\n",
        "not strictly increasing at data row 3": "time,distance\n0,1\n1,2\n1,3\n",
        "NaN or infinite value at data row 2": "time,distance\n0,1\n1,nan\n",
        "at least two samples": "time,distance\n0,1\n",
    }
    for message, text in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=message):
            Disturbance.from_data([{"kind": "log", "file": str(bad)}]).evaluate([0.0])
    with pytest.raises(ConfigError, match="does not exist"):
        Disturbance.from_data([{"kind": "log", "file": str(tmp_path / "nope.csv")}]).evaluate([0.0])


def test_bad_components_are_refused():
    with pytest.raises(ConfigError, match="positive frequency"):
        Disturbance.from_data([{"kind": "sine", "amplitude": 0.01}])
    with pytest.raises(ConfigError, match=r"kind: must be one of"):
        Disturbance.from_data([{"kind": "square"}])
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['amp'\]"):
        Disturbance.from_data([{"kind": "step", "amp": 1}])
