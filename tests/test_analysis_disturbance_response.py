"""The linear loop's wall and brush response (``analysis.disturbance_response``) against the linear
station's closed loops, and the screen built on it."""

import dataclasses
import math

import numpy as np
import pytest

from ropeclean_drake.analysis.disturbance_response import band_response, predict_draw, wall_response
from ropeclean_drake.config import load_dataclass
from ropeclean_drake.control import ControllerConfig
from ropeclean_drake.control.designs import controller_overrides
from ropeclean_drake.montecarlo.tasks import contact_overrides
from ropeclean_drake.scenarios import load_scenario, run_scenario


# The first tuner's design (the ``robust`` preset before the screen; git history), which the
# Monte-Carlo found overloading the wall on stiff contacts with little damping.
RESONANT = {"gains": {"M": 2936.88, "B": 150931.5, "k0": 316167.1, "kp": 23.7807, "kd": 0.0103655, "ki": 1.17574,
                      "eta": 6.45264},
            "dob": {"cutoff_hz": 2.636778, "kind": "binomial"},
            "smc": {"c": 1.0, "lam": 0.1302789, "switching_gain": 0.0087876, "boundary_layer": 6.99706}}


def _overrides(name):
    return {**(RESONANT if name == "resonant" else controller_overrides(name)), "allow_unstable_gains": True}


def _design(name):
    return load_dataclass(ControllerConfig, _overrides(name), "c")


def _brush_ripple(name, mode, plant, rpm):
    """Amplitude (N) of side 1's force at the brush frequency, brush alone (no wall, no noise)."""
    scenario = dataclasses.replace(load_scenario("sim_sine_0.4hz_30mm_brush"), wall=[], brush_rpm=rpm)
    station = {"brush": {"preset": "general", "side_phase": (0.0, 0.0), "amplitude": 3e-3},
               "load_cell": {"noise_std": 0.0}, **contact_overrides("linear", plant[2], plant[1], (plant[0], plant[0]))}
    r = run_scenario(scenario, mode, "linear", station_overrides=station, controller_overrides=_overrides(name))
    keep = r.t > 4.0
    x, t = r.force[keep, 0], r.t[keep]
    return 2 * abs(np.mean((x - x.mean()) * np.exp(-2j * math.pi * rpm / 60 * t)))


@pytest.mark.parametrize("name, mode, plant, rpm", [
    ("resonant", "ftic+dob", (1.0, 0.14, 1.43), 156.0),        # near that design's peak on stone
    ("thesis-tuned", "ftic+dob+smc", (1.0, 0.3, 1.3), 260.0),  # the SMC's in-layer PI counted
])
def test_the_predicted_brush_ripple_is_the_linear_stations(name, mode, plant, rpm):
    c = _design(name)
    F, _ = wall_response(c.impedance_gains(), c.dob, plant, [rpm / 60],
                         c.smc if "smc" in mode else None)
    predicted = abs(F[0]) * 3e-3
    assert _brush_ripple(name, mode, plant, rpm) == pytest.approx(predicted, rel=0.12)


def test_the_band_response_finds_the_first_tuned_designs_brush_resonance():
    """The first tuned design amplifies the brush on a stiff contact with little damping (the
    Monte-Carlo's takeovers, README), and not on the identified contact."""
    c = _design("resonant")
    plants = [(1.0, b, k) for b in (0.1, 1.0, 2.0) for k in (0.5, 1.0, 1.6)]
    r = band_response(c.impedance_gains(), c.dob, plants, eccentricity=4.5e-3)
    assert r["force_plant"] == (1.0, 0.1, 1.6) and r["force"] > 60.0
    soft = band_response(c.impedance_gains(), c.dob, [(1.0, 1.0, 1.0)], eccentricity=4.5e-3)
    assert soft["force"] < 25.0
    # one draw's prediction: the worse side of the two band plants it names
    draw = {"a0_scale_left": 1.0, "a0_scale_right": 1.0, "be_scale": 0.1, "ke_scale": 1.6, "brush_rpm": 200.0}
    p = predict_draw(c.impedance_gains(), c.dob, draw, [(0.03, 0.4)], 4.5e-3)
    F, _ = wall_response(c.impedance_gains(), c.dob, (1.0, 0.1, 1.6), [0.4, 200 / 60])
    assert p["peak"] == pytest.approx(abs(F[0]) * 0.03 + abs(F[1]) * 4.5e-3)
    assert p["std"] == pytest.approx(math.hypot(abs(F[0]) * 0.03, abs(F[1]) * 4.5e-3) / math.sqrt(2))


def test_the_thesis_models_sine_cell_bound_and_the_stations_steady_state_agree():
    """Under the thesis's model (``contact.disturbance: plant-input``) with the Sec. 5.2 gains, the
    linear station's FTIC force max-min over the last period of the 0.1 Hz, 30 mm sine is the analytic
    2 A |F/w| at Pn (within 2 %: the station samples at 1 ms). Over every wall whose loop is stable
    the steady max-min stays below 21.6 N +- 2 N, and a stiff wall tends to 2 A / |C'(j w)|, C' of
    (4.39) written out here: the thesis's 37.66 N is out of reach of its own model."""
    import math

    from ropeclean_drake.analysis.cell_bounds import sine_cell_bound
    from ropeclean_drake.model.gains import PRESETS
    g = PRESETS["thesis-sim"]
    bound = sine_cell_bound(g, None, 0.03, 0.1)
    r = run_scenario("sim_sine_0.1hz_30mm", "ftic", "linear",
                     station_overrides={"contact": {"disturbance": "plant-input"}, "load_cell": {"noise_std": 0.0}})
    steady = r.t > r.t[-1] - 10.0
    assert np.ptp(r.force[steady, 0]) == pytest.approx(bound["nominal"], rel=0.02)
    assert r.metrics["max_min_steady_left"] == pytest.approx(np.ptp(r.force[r.t >= 11.0 - 1e-9, 0]), rel=1e-12)
    assert r.metrics["max_min_left"] > r.metrics["max_min_steady_left"]   # the thesis's window holds the start-up
    s = 2j * math.pi * 0.1
    c = (g.eta + 1) * (g.kd * s ** 2 + (g.kp + 1) * s + g.ki) / (g.M * s ** 3 + g.B * s ** 2 + g.k0 * s)
    assert bound["stiff_limit"] == pytest.approx(2 * 0.03 / abs(c), rel=1e-9)
    assert 19.6 < bound["sup"] < 23.6 and bound["nominal"] <= bound["sup"] <= bound["stiff_limit"] * 1.001
    assert bound["unstable"] > 0   # the stiffest walls destabilise FTIC with these gains: no steady state there
