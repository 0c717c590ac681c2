"""Property-based fuzzing of every input format a user writes: scenario, gain, controller
and bench YAML, and sysid / spectrum CSV logs. Every input gives a result or a one-line
configuration error (a ``ValueError``, of which ``ConfigError`` is one), never another exception.

2400 generated inputs in all (400 per format), a fixed seed so that CI is repeatable.
"""

import math
import tempfile
from pathlib import Path

import numpy as np
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from ropeclean_drake.analysis import spectrum, sysid
from ropeclean_drake.control import ControllerConfig, ImpedanceGains, check_controller
from ropeclean_drake.physics.disturbances import load_distance_log
from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.scenarios import load_scenario

EXAMPLES = 400
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
WORK = Path(tempfile.mkdtemp(prefix="ropeclean_fuzz_"))

numbers = st.one_of(st.integers(-10 ** 6, 10 ** 6), st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-1e3, 1e3), st.sampled_from([0, 1, -1, 0.5, 1e-9, 1e12]))
scalars = st.one_of(numbers, st.booleans(), st.none(), st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=8)


def mapping(known: dict):
    """Mostly the format's own keys with plausible or wild values, sometimes a stray key."""
    entries = {k: st.one_of(v, values) for k, v in known.items()}
    return st.fixed_dictionaries({}, optional={**entries, "stray": values})


def as_text(data, mangle: str) -> str:
    text = yaml.safe_dump(data, allow_unicode=True) if not isinstance(data, str) else data
    return text + mangle


def one_line_error_or_result(call):
    try:
        return call()
    except ValueError as err:                     # ConfigError included
        message = str(err)
        assert message and "\n" not in message, f"multi-line error: {message!r}"
        return None


def write(name: str, text: str) -> Path:
    path = WORK / name
    path.write_text(text)
    return path


wall_component = st.fixed_dictionaries({}, optional={
    "kind": st.sampled_from(["step", "ramp", "sine", "log", "chirp"]), "channel": st.sampled_from(["offset", "angle", "x"]),
    "amplitude": numbers, "frequency": numbers, "start": numbers, "stop": numbers, "rate": numbers,
    "rise_time": numbers, "file": st.sampled_from(["climbing_9m_min.csv", "missing.csv", "../bad.csv"]),
    "scale": numbers})
scenario_fields = {"duration": numbers, "force_reference": numbers, "gains": st.sampled_from(
    ["thesis-sim", "thesis-tuned", "nope", "g.yaml"]), "brush": st.sampled_from(["none", "general", "spiral", "v", "x"]),
    "brush_rpm": numbers, "window": st.lists(numbers, max_size=3), "wall": st.lists(wall_component, max_size=3),
    "kind": st.sampled_from(["simulation", "experiment", "other"])}
gain_fields = {k: numbers for k in ("M", "B", "K", "k0", "kp", "kd", "ki", "eta")}
gain_fields["units"] = st.sampled_from(["si", "thesis", "imperial"])
plausible = st.one_of(st.floats(0, 500), st.sampled_from([0.0, 1e-6, 1e9]))
complete_gains = st.fixed_dictionaries({"units": st.just("thesis"), **{k: plausible for k in
                                        ("M", "B", "K", "kp", "kd", "ki", "eta")}})
gain_files = st.one_of(mapping(gain_fields), complete_gains)


@seed(9)
@FUZZ
@given(mapping(scenario_fields), st.sampled_from(["", "\n:", "\n- x", "\t{"]))
def test_fuzz_scenario_yaml(data, mangle):
    path = write("scenario.yaml", as_text(data, mangle))

    def load_and_evaluate():
        scenario = load_scenario(str(path))
        t = np.linspace(0, min(scenario.duration, 50.0), 200)
        out = scenario.disturbance.evaluate(t)
        assert out.shape == (200, 2)
        return scenario
    one_line_error_or_result(load_and_evaluate)


@seed(10)
@FUZZ
@given(gain_files, st.sampled_from(["", "", "", "\n:", "]"]))
def test_fuzz_gain_yaml(data, mangle):
    path = write("gains.yaml", as_text(data, mangle))

    def load_and_check():
        gains = ImpedanceGains.from_file(str(path))
        verdict = check_controller(ControllerConfig(mode="ftic+dob", gains=gains))
        assert isinstance(verdict["loop"]["stable"], bool)
        return gains
    one_line_error_or_result(load_and_check)


@seed(11)
@FUZZ
@given(mapping({"mode": st.sampled_from(["ftic", "ftic+dob", "ftic+dob+smc", "pid"]),
                "gains": st.one_of(st.sampled_from(["thesis-sim", "thesis-tuned", "bad"]), mapping(gain_fields),
                                   complete_gains.map(lambda g: {("k0" if k == "K" else k): v * (1000 if k in "MBK" else 1)
                                                                 for k, v in g.items() if k != "units"})),
                "control_period": numbers, "force_ramp_rate": numbers, "max_nut_speed": numbers,
                "dob": mapping({"cutoff_hz": numbers, "kind": st.sampled_from(["butterworth", "binomial", "x"]),
                                "max_estimate": numbers, "delay_steps": numbers}),
                "smc": mapping({"c": numbers, "lam": numbers, "switching_gain": numbers, "boundary_layer": numbers}),
                "check_stiffness": numbers, "allow_unstable_gains": st.booleans()}),
       st.sampled_from(["", "\n:", "\n  - ["]))
def test_fuzz_controller_yaml(data, mangle):
    text = as_text(data, mangle)

    def load_and_check():
        config = ControllerConfig.from_yaml(text)
        check_controller(config)
        return config
    one_line_error_or_result(load_and_check)


@seed(12)
@FUZZ
@given(mapping({"interface": st.sampled_from(["virtual", "socketcan", 3]), "channel": values,
                "bitrate": numbers, "control_rate": numbers,
                "drives": mapping({"screw_nodes": st.lists(numbers, max_size=3), "brush_node": numbers,
                                   "heartbeat_ms": numbers, "sdo_timeout": numbers, "encoder_pulses": numbers,
                                   "gear_ratio": numbers, "lead": numbers}),
                "load_cells": mapping({"source": st.sampled_from(["analog", "sensor_node", "x"]),
                                       "gain": st.lists(numbers, max_size=3), "capacity": numbers}),
                "limits": mapping({"max_nut_speed": numbers, "force_factor": numbers, "ir_obstacle": numbers,
                                   "stale_timeout": numbers})}),
       st.sampled_from(["", "\n:"]))
def test_fuzz_bench_yaml(data, mangle):
    text = as_text(data, mangle)
    one_line_error_or_result(lambda: BenchConfig.load(text))


def csv_text(header, rows, mangle):
    lines = [",".join(header)] + [",".join(str(v) for v in row) for row in rows]
    return "\n".join(lines) + mangle


cells = st.one_of(numbers, st.text(max_size=5), st.just(""))


@seed(13)
@FUZZ
@given(st.lists(st.sampled_from(["time", "command_1", "force_1", "command_2", "force_2", "x"]), min_size=0,
                max_size=6, unique=True),
       st.integers(0, 80), st.floats(0.001, 0.1), st.booleans(), st.lists(cells, max_size=4),
       st.sampled_from(["", "\n", "\n1,2", "\n#c"]))
def test_fuzz_sysid_log(header, n, dt, clean, noise, mangle):
    t = np.arange(n) * dt
    rows = []
    for k in range(n):
        row = {"time": t[k], "command_1": 0.008 * math.sin(2 * math.pi * 0.4 * t[k]),
               "force_1": 30 + 18 * math.sin(2 * math.pi * 0.4 * t[k] - 0.3),
               "command_2": 0.0, "force_2": 30.0, "x": 1}
        values_ = [row[h] for h in header]
        if not clean and noise and k % 7 == 3:
            values_[k % max(len(values_), 1) if values_ else 0:1] = noise[:1]
        rows.append(values_)
    path = write("sysid.csv", csv_text(header, rows, mangle))

    def load_and_fit():
        tt, cmd, force = sysid.load_bench_log(path)
        return sysid.response_from_log(tt, cmd, force)
    one_line_error_or_result(load_and_fit)


@seed(14)
@FUZZ
@given(st.lists(st.sampled_from(["time", "distance", "other"]), max_size=3, unique=True), st.integers(0, 300),
       st.sampled_from([0.01, 0.05, "uneven", "back"]), st.lists(cells, max_size=3),
       st.sampled_from(["linear", "constant", "none", "quadratic"]), st.sampled_from(["", "\n", "\nx,y"]))
def test_fuzz_spectrum_log(header, n, step, noise, detrend, mangle):
    if step == "uneven":
        t = np.cumsum(np.random.default_rng(n).uniform(0.005, 0.02, n))
    elif step == "back":
        t = np.arange(n)[::-1] * 0.01
    else:
        t = np.arange(n) * step
    rows = []
    for k in range(n):
        row = {"time": t[k], "distance": 0.02 * math.sin(0.7 * t[k]), "other": 0}
        values_ = [row[h] for h in header]
        if noise and k % 11 == 5 and values_:
            values_[0] = noise[0]
        rows.append(values_)
    path = write("spectrum.csv", csv_text(header, rows, mangle))

    def load_and_analyse():
        tt, x = load_distance_log(path)
        return spectrum.amplitude_spectrum(tt, x, detrend=detrend)
    one_line_error_or_result(load_and_analyse)
