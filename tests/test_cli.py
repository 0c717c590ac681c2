"""sysid refuses arguments that cannot give a fit before any experiment runs."""

import time

import numpy as np
import pytest

from ropeclean_drake.cli import main


def test_sysid_refuses_bad_arguments_at_once(capsys, tmp_path):
    for argv, needle in ((["--amplitude", "-0.008"], "--amplitude must be a positive"),
                         (["--freqs", "0.4"], "at least 2 distinct frequencies"),
                         (["--freqs", "0.4", "-1"], "positive frequencies"),
                         (["--amplitude", "nan"], "--amplitude must be a positive")):
        start = time.perf_counter()
        assert main(["sysid", "--out", str(tmp_path)] + argv) == 2
        assert time.perf_counter() - start < 1.0          # refused before the experiment ran
        err = capsys.readouterr().err.strip()
        assert needle in err and err.count("\n") == 0, err


def test_sysid_warns_on_non_physical_and_ill_conditioned_fits():
    """The thesis's 6-point 0.1-1.5 Hz experiment with 1 % noise: the free fit is non-physical and
    ill-conditioned, and the warning says which frequencies would pin it; a sweep across the poles
    and the thesis's two-parameter family give no warning."""
    import numpy as np

    from ropeclean_drake.analysis import sysid
    from ropeclean_drake.analysis.fit_diagnostics import fit_warnings
    pn = sysid.thesis_nominal_plant()
    rng = np.random.default_rng(0)
    freqs = np.array(sysid.DEFAULT_FREQS_HZ)
    H = pn.frequency_response(freqs) * (1 + 0.01 * (rng.normal(size=6) + 1j * rng.normal(size=6)))
    warnings = fit_warnings(freqs, H, sysid.fit_two_pole_one_zero(freqs, H))
    assert any(w.startswith("non-physical fit: b1 = -") for w in warnings)
    assert any("ill-conditioned" in w and "poles lie near 3.4 Hz" in w and "add frequencies" in w for w in warnings)
    family = sysid.fit_two_pole_one_zero(freqs, H, fixed=sysid.THESIS_FAMILY)
    assert fit_warnings(freqs, H, family, fixed=sysid.THESIS_FAMILY) == []
    wide = np.logspace(-1, np.log10(15), 20)
    Hw = pn.frequency_response(wide) * (1 + 0.01 * (rng.normal(size=20) + 1j * rng.normal(size=20)))
    assert fit_warnings(wide, Hw, sysid.fit_two_pole_one_zero(wide, Hw)) == []


def test_simulate_takes_gains_cutoff_q_kind_and_writes_csv(tmp_path, capsys):
    import csv
    out = tmp_path / "ts.csv"
    assert main(["simulate", "sim_sine_0.1hz_30mm", "--plant", "linear", "--mode", "ftic+dob", "--gains",
                 "thesis-tuned", "--cutoff", "1.2", "--q-kind", "binomial", "--csv", str(out),
                 "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "std (N)" in text and "max_min (N)" in text and "std_steady (N)" in text
    for unsettled in ("settling_time", "overshoot", "steady_state_error"):   # a sine never settles
        assert unsettled not in text
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 21001 and "dob_estimate_1_m" in rows[0] and "force_1_N" in rows[0]
    from ropeclean_drake.scenarios import load_scenario    # the wall, as the scenario moves it
    t = np.array([float(r["time_s"]) for r in rows])
    wall = load_scenario("sim_sine_0.1hz_30mm").disturbance.evaluate(t)
    assert np.allclose([float(r["wall_offset_m"]) for r in rows], wall[:, 0], atol=1e-9)
    assert np.ptp(wall[:, 0]) == pytest.approx(0.06, rel=1e-3) and "wall_angle_rad" in rows[0]
    assert main(["simulate", "sim_step_30mm", "--plant", "linear", "--mode", "ftic", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "settling_time (s)" in text and "overshoot (N)" in text and "steady_state_error (N)" in text


def test_paths_in_a_scenario_file_are_relative_to_it(tmp_path, monkeypatch):
    """gains: and a log's file: next to the scenario YAML, run from another folder."""
    import shutil

    from ropeclean_drake.scenarios import SCENARIO_DIR, load_scenario, run_scenario
    folder = tmp_path / "mine"
    folder.mkdir()
    shutil.copy(SCENARIO_DIR / "climbing_9m_min.csv", folder / "wall.csv")
    (folder / "gains.yaml").write_text("units: thesis\nM: 1\nB: 50\nK: 100\nkp: 6\nkd: 0.06\nki: 20\neta: 6\n")
    (folder / "climb.yaml").write_text("duration: 2.0\ngains: gains.yaml\n"
                                       "wall:\n  - {kind: log, file: wall.csv, scale: -1.0}\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scenario = load_scenario(str(folder / "climb.yaml"))
    assert scenario.gains == str(folder / "gains.yaml")
    r = run_scenario(scenario, "ftic", "linear")
    assert r.t[-1] == 2.0 and np.isfinite(r.metrics["std"])


def test_every_commands_help_renders_without_escapes_left_in():
    """argparse %-formats an argument's help but prints a description as written, so a "%%" there
    shows as "%%" (it did in `calibrate --help`)."""
    import argparse

    from ropeclean_drake.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        text = command.format_help()
        assert "%%" not in text and "%(" not in text, name
    assert "%%" not in parser.format_help()


def test_a_missing_scenario_file_is_named_as_such(capsys, tmp_path):
    assert main(["simulate", str(tmp_path / "mine.yaml"), "--plant", "linear", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no such scenario file" in err and "known:" not in err


def test_a_closed_pipe_stops_quietly():
    """`ropeclean scenarios | true` (the reader gone before the first line): no error, no traceback."""
    import subprocess
    import sys
    run = subprocess.run(f"{sys.executable} -m ropeclean_drake.cli scenarios | true", shell=True,
                         capture_output=True, text=True, timeout=60)
    assert run.stderr == ""


def test_every_option_with_a_default_shows_it_in_help():
    import argparse

    from ropeclean_drake.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        text = " ".join(command.format_help().split())
        for action in command._actions:
            if (action.option_strings and action.default not in (None, False, argparse.SUPPRESS)
                    and not isinstance(action, argparse._StoreTrueAction)):
                assert "default" in (action.help or ""), (name, action.option_strings)
        assert "(default: multibody)" in text or name != "simulate"
    montecarlo = " ".join(sub.choices["montecarlo"].format_help().split())
    assert "station (default linear)" in montecarlo


def test_presets_prints_every_preset_and_design_with_its_values(capsys):
    from ropeclean_drake.control import PRESETS
    from ropeclean_drake.control.designs import controller_designs
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    for name, gains in PRESETS.items():
        line = next(line for line in out.splitlines() if line.split()[:1] == [name])
        assert f"ki {gains.in_thesis_units()['ki']:g} " in line + " " and f"kp {gains.kp:g}" in line
    assert all(name in out for name in controller_designs()) and "dob binomial" in out


def test_a_gains_file_may_name_a_base_preset_and_change_some_gains(tmp_path):
    from ropeclean_drake.config import ConfigError
    from ropeclean_drake.control import PRESETS, ImpedanceGains
    from ropeclean_drake.control.designs import controller_overrides
    (tmp_path / "thesis.yaml").write_text("base: thesis-tuned\nunits: thesis\nki: 30\nK: 120\n")
    g = ImpedanceGains.load(str(tmp_path / "thesis.yaml"))
    tuned = PRESETS["thesis-tuned"]
    assert (g.ki, g.k0, g.kp, g.kd, g.M) == (30.0, 120e3, tuned.kp, tuned.kd, tuned.M)
    (tmp_path / "si.yaml").write_text("base: thesis-sim\nkd: 0.02\n")
    assert ImpedanceGains.load(str(tmp_path / "si.yaml")) == ImpedanceGains(**{**PRESETS["thesis-sim"].__dict__, "kd": 0.02})
    assert ImpedanceGains.load({"base": "thesis-initial", "ki": 7.0}).ki == 7.0
    (tmp_path / "bad.yaml").write_text("base: thesis-best\nki: 30\n")
    with pytest.raises(ConfigError, match="base must be a preset"):
        ImpedanceGains.load(str(tmp_path / "bad.yaml"))
    (tmp_path / "part.yaml").write_text("ki: 30\n")
    with pytest.raises(ConfigError, match="missing gain.*base:"):
        ImpedanceGains.load(str(tmp_path / "part.yaml"))
    with pytest.raises(ConfigError, match="no such file"):
        controller_overrides(str(tmp_path / "none.yaml"))


def test_a_missing_gains_file_is_named_as_such(capsys, tmp_path):
    assert main(["simulate", "sim_step_30mm", "--gains", str(tmp_path / "mine.yaml"), "--plant", "linear",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "unknown gains" not in err


def test_figure_titles_have_no_empty_brackets():
    from ropeclean_drake.report import figure_title
    from ropeclean_drake.scenarios import load_scenario
    assert "[Fig. 5.7, Table 5.2]" in figure_title(load_scenario("sim_step_30mm"), "linear")
    from ropeclean_drake.scenarios.catalog import Scenario
    mine = Scenario(name="mine", title="my wall")
    assert figure_title(mine, "multibody") == "my wall  (multibody station)"


def test_sysid_flags_a_free_fit_outside_the_band_that_its_data_cannot_tell_from_pn():
    """The multibody station's 6 points sit within 3 % of Pn, yet the free fit puts a0 24 % off:
    the warning says the coefficients trade and points to --thesis-family, whose fit is inside."""
    from ropeclean_drake.analysis import sysid
    from ropeclean_drake.analysis.fit_diagnostics import fit_warnings
    pn = sysid.thesis_nominal_plant()
    freqs = np.array(sysid.DEFAULT_FREQS_HZ)
    ratio = np.array([1.0, 1.0, 1.0, 1.002, 1.009, 1.028]) * np.exp(1j * np.radians([0, 0, 0.1, 0.3, 0.5, 0.2]))
    H = pn.frequency_response(freqs) * ratio
    free = sysid.fit_two_pole_one_zero(freqs, H)
    assert not sysid.inside_thesis_band(free)["a0"]["inside"]
    warnings = fit_warnings(freqs, H, free)
    assert any("a0 outside the band" in w and "--thesis-family" in w for w in warnings)
    family = sysid.fit_two_pole_one_zero(freqs, H, fixed=sysid.THESIS_FAMILY)
    assert all(b["inside"] for b in sysid.inside_thesis_band(family).values())
    assert fit_warnings(freqs, H, family, fixed=sysid.THESIS_FAMILY) == []


def test_a_run_tells_its_progress_without_changing_its_samples():
    from ropeclean_drake.scenarios import run_scenario
    from ropeclean_drake.scenarios.runner import PROGRESS_STEP
    seen = []
    told = run_scenario("sim_step_30mm", "ftic+dob", "linear", progress=seen.append)
    quiet = run_scenario("sim_step_30mm", "ftic+dob", "linear")
    assert np.array_equal(told.force, quiet.force) and np.array_equal(told.command, quiet.command)
    assert seen[0] == PROGRESS_STEP and seen[-1] == told.t[-1] and np.allclose(np.diff(seen), PROGRESS_STEP)


def test_simulate_shows_the_simulated_seconds_as_it_goes(tmp_path, capsys):
    assert main(["simulate", "sim_step_30mm", "--plant", "linear", "--mode", "ftic", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err.replace("\r", "\n")
    assert "0.5/11.0 s simulated" in err and "5.0/11.0 s simulated" in err


def test_compare_moves_its_bar_while_the_runs_go_on(tmp_path, capsys):
    assert main(["compare", "--plant", "linear", "--scenarios", "sim_sine_0.1hz_30mm", "--modes", "ftic",
                 "ftic+dob", "--jobs", "1", "--out", str(tmp_path)]) == 0
    states = {part.split("|")[0].strip() for part in capsys.readouterr().err.replace("\r", "\n").splitlines()
              if "s simulated" in part}
    assert len(states) >= 3, states        # more states than runs: it moved within a run
