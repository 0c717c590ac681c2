"""Bench stops a user can rely on: SIGTERM and SIGINT at any moment, start-up
included, lead to the same orderly stop; exit codes by cause; a log that explains itself; one line
for a bench that does not answer."""

import pytest
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from ropeclean_drake.hardware import station as hardware_station
from ropeclean_drake.realtime.runner import (EXIT_CODES, LOG_COLUMNS, BenchResult, log_comments, read_log,
                                             run_bench)

REPO = Path(__file__).resolve().parents[1]


def bench_command(*args):
    return [sys.executable, "-m", "ropeclean_drake.cli", "bench", *args]


def data_rows(path: Path) -> int:
    if not path.exists():
        return 0
    return sum(1 for line in path.read_text().splitlines() if line and not line.startswith("#")) - 1


@pytest.mark.realtime
def test_sigterm_mid_run_stops_in_order(tmp_path):
    log = tmp_path / "log.csv"
    proc = subprocess.Popen(bench_command("--emulate", "--duration", "30", "--log", str(log)), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while data_rows(log) < 250 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.1)
        if proc.poll() == EXIT_CODES["slow"]:          # the run measured this host too slow for 500 Hz
            pytest.skip(f"this host cannot hold the bench's rate now: {proc.communicate(timeout=10)[1].strip()}")
        assert data_rows(log) >= 250, proc.communicate(timeout=10)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == EXIT_CODES["interrupt"] == 3, (out, err)
    comments = log_comments(log)
    assert "stopped_by: interrupt (SIGTERM)" in comments
    assert ("stop: retracted to x1_min; quick stop then disable confirmed by every drive (screw 1 switch on disabled, "
            "screw 2 switch on disabled, brush switch on disabled)") in comments
    assert "exit_code: 3 (interrupt)" in comments
    bench_time = float(out.split(" s of bench time")[0].split()[-1])
    assert 0.4 < bench_time < 30.0                     # the time run, not the 30 s planned
    assert "of 30 s planned" in out and "Traceback" not in err
    data = read_log(log)
    assert len(data["time"]) >= 250 and data["safety_mode_name"][0] == "run"


def test_interrupt_during_startup_stops_in_order(tmp_path, monkeypatch):
    """Ctrl-C while the drives are being enabled: no traceback, the drives disabled, a log."""
    original = hardware_station.CanIo.start
    disabled = []
    before = signal.getsignal(signal.SIGINT)   # SIG_IGN when the tests run in a background job

    def interrupted_start(self):
        original_stop = self.stop
        self.stop = lambda *a, **k: (disabled.append(True), original_stop(*a, **k))
        os.kill(os.getpid(), signal.SIGINT)
        return original(self)
    monkeypatch.setattr(hardware_station.CanIo, "start", interrupted_start)
    result = run_bench(realtime=False, duration=1.0, log_path=tmp_path / "log.csv")
    assert result.cause == "interrupt" and result.exit_code == 3
    assert result.stopped_by == "interrupt (SIGINT)" and disabled
    assert "stopped_by: interrupt (SIGINT)" in log_comments(result.log)
    assert signal.getsignal(signal.SIGINT) is before      # handlers restored to what they were
    monkeypatch.setattr(hardware_station.CanIo, "start", original)
    again = run_bench(realtime=False, duration=0.2, log_path=tmp_path / "again.csv")   # the bus was released
    assert again.exit_code == 0 and again.rows == 101


def test_exit_codes_by_cause(tmp_path):
    takeover = run_bench(scenario="sim_obstacle_retract", mode="ftic", realtime=False, duration=6.0,
                         log_path=tmp_path / "obstacle.csv")
    assert takeover.stopped_by == "end" and takeover.exit_code == 5
    assert any("safety retract (cause: overload" in e for e in takeover.events)
    assert any(line.startswith("event t = ") for line in log_comments(takeover.log))
    for stopped_by, code in (("end", 0), ("fault: communication", 4), ("error: boom", 1),
                             ("interrupt", 3), ("unreachable: node 1", 6)):
        r = BenchResult(Path("x"), 0, 1.0, 1.0, 0, None, stopped_by, None, None)
        assert r.exit_code == code, stopped_by


def test_log_header_explains_every_column(tmp_path):
    result = run_bench(realtime=False, duration=0.2, log_path=tmp_path / "log.csv")
    header = [line for line in result.log.read_text().splitlines() if line.startswith("#   ")]
    explained = " ".join(line.split(":")[0] for line in header)
    for column in LOG_COLUMNS:
        stem = column.rstrip("_1234")
        assert column in explained or stem in explained, column
    assert any("4 limit" in line for line in header)           # status codes spelled out


def test_a_bench_that_does_not_answer_says_so_in_one_line(tmp_path):
    """No drives on the configured bus: one line naming the node, the interface and what to check."""
    proc = subprocess.run(bench_command("--config", "hardware/bench.yaml", "--duration", "1", "--log",
                                        str(tmp_path / "log.csv")), cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == EXIT_CODES["unreachable"] == 6
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "node 1" in lines[0] and "interface 'virtual'" in lines[0] and "check" in lines[0]
    assert any(c.startswith("traceback") for c in log_comments(tmp_path / "log.csv"))   # kept, in the log


def test_completed_run_exits_zero(tmp_path):
    proc = subprocess.run(bench_command("--emulate", "--fast", "--duration", "0.5", "--log", str(tmp_path / "l.csv")),
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "stopped by: end" in proc.stdout and "0.50 s of bench time (of 0.5 s planned)" in proc.stdout


def test_a_host_too_slow_stops_before_the_run_in_one_line_with_its_own_exit_code(tmp_path, monkeypatch, capsys):
    """The check at the start pose, made to see a slow host on the lock-step path (deterministic):
    exit code 7, one line saying what to try, the drives stopped in order, no drive fault."""
    from ropeclean_drake.cli import main
    from ropeclean_drake.hardware import host_timing
    monkeypatch.setattr(host_timing, "judged", lambda io: True)
    monkeypatch.setattr(host_timing, "paced_cycles", lambda io, n: 0.9)
    log = tmp_path / "log.csv"
    code = main(["bench", "--emulate", "--fast", "--duration", "1", "--log", str(log)])
    out, err = capsys.readouterr()
    assert code == EXIT_CODES["slow"] == 7
    assert err.count("\n") == 1 and "this host cannot hold 500 Hz: 90% of 250 paced cycles" in err
    assert "try --fast" in err.lower() and "a lower --rate" in err
    comments = log_comments(log)
    assert any(c.startswith("stop at bring-up: quick stop then disable confirmed by every drive") for c in comments)
    assert not any(c.startswith("traceback") for c in comments) and "exit_code: 7 (slow)" in comments


def test_metrics_only_over_the_window_that_ran(tmp_path, capsys):
    from ropeclean_drake.cli import main
    assert main(["bench", "--emulate", "--fast", "--duration", "0.5", "--log", str(tmp_path / "log.csv")]) == 0
    out = capsys.readouterr().out
    assert "force STD and max-min: none (they start at t = 1 s; the run ended at 0.50 s)" in out


def test_a_bring_up_that_fails_while_the_heartbeat_starved_is_called_a_slow_host():
    """On a paced bus, a drive that quick-stopped by itself while the master's heartbeat went quiet
    for more than half its consumer time is the host's slowness, said so; otherwise the error stays."""
    import types

    from ropeclean_drake.hardware.config import BenchConfig
    from ropeclean_drake.hardware.epos2 import DriveError
    from ropeclean_drake.hardware.host_timing import HostTooSlow, explain
    err = DriveError("screw 1 (node 1) left operation enabled while homing: quick stop active")
    quiet = types.SimpleNamespace(emcy=[])
    io = types.SimpleNamespace(bench=BenchConfig.load(), lockstep=False, heartbeat_gap=0.08, drives=[quiet], peer=None)
    slow = explain(io, err)
    assert isinstance(slow, HostTooSlow) and "the master's heartbeat went out up to 80 ms apart" in str(slow)
    assert "left operation enabled while homing" in str(slow)
    on_time = {**vars(io), "heartbeat_gap": 0.03}
    assert explain(types.SimpleNamespace(**on_time), err) is err
    assert explain(types.SimpleNamespace(**{**vars(io), "lockstep": True}), err) is err
    # the drives lost it (EMCY 0x8130) though the master sent on time: the host, when they share its interpreter
    lost = {**on_time, "drives": [types.SimpleNamespace(emcy=[(0x8130, "CAN life guard / heartbeat")])]}
    assert "lost the master's heartbeat (EMCY 0x8130)" in str(explain(types.SimpleNamespace(**{**lost, "peer": object()}), err))
    assert explain(types.SimpleNamespace(**{**lost, "peer": None}), err) is err       # a real bench: its bus, say
