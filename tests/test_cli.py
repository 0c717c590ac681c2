"""sysid refuses arguments that cannot give a fit before any experiment runs (issue 9, item 5)."""

import time

import numpy as np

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
    pn = sysid.thesis_nominal_plant()
    rng = np.random.default_rng(0)
    freqs = np.array(sysid.DEFAULT_FREQS_HZ)
    H = pn.frequency_response(freqs) * (1 + 0.01 * (rng.normal(size=6) + 1j * rng.normal(size=6)))
    warnings = sysid.fit_warnings(freqs, H, sysid.fit_two_pole_one_zero(freqs, H))
    assert any(w.startswith("non-physical fit: b1 = -") for w in warnings)
    assert any("ill-conditioned" in w and "poles lie near 3.4 Hz" in w and "add frequencies" in w for w in warnings)
    family = sysid.fit_two_pole_one_zero(freqs, H, fixed=sysid.THESIS_FAMILY)
    assert sysid.fit_warnings(freqs, H, family, fixed=sysid.THESIS_FAMILY) == []
    wide = np.logspace(-1, np.log10(15), 20)
    Hw = pn.frequency_response(wide) * (1 + 0.01 * (rng.normal(size=20) + 1j * rng.normal(size=20)))
    assert sysid.fit_warnings(wide, Hw, sysid.fit_two_pole_one_zero(wide, Hw)) == []


def test_simulate_takes_gains_cutoff_q_kind_and_writes_csv(tmp_path, capsys):
    import csv
    out = tmp_path / "ts.csv"
    assert main(["simulate", "sim_sine_0.1hz_30mm", "--plant", "linear", "--mode", "ftic+dob", "--gains",
                 "thesis-tuned", "--cutoff", "1.2", "--q-kind", "binomial", "--csv", str(out),
                 "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "std (N)" in text and "max_min (N)" in text
    assert "settling_time" not in text                      # a sine never settles
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 21001 and "dob_estimate_1_m" in rows[0] and "force_1_N" in rows[0]
    assert main(["simulate", "sim_step_30mm", "--plant", "linear", "--mode", "ftic", "--out", str(tmp_path)]) == 0
    assert "settling_time (s)" in capsys.readouterr().out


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
