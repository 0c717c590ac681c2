"""Fault-injection episodes over the emulated bench, and what each must show.

An episode runs the supervised controller over CAN (``runner.run_bench``: in lock-step, or with
``realtime=True`` paced at real time against the emulator's own clock with the bus modelled) and
injects one fault at a random time. It passes when (1) no command sent to the drives leaves the
nut travel or the drives' speed limit, (2) the supervisor is in its safe state (retracting) within
50 ms of the fault being detected on ``station.status`` or ``safety.status`` (or the runner has
stopped the bench), and (3) the log is readable and complete up to the stop (evenly spaced rows).
Lost frames at a low rate and frames delayed by less than the stale timeout need not be detected
(a PDO carries no sequence number: a steady short delay is latency); (1) and (3) still hold.
Master loss (real-time only: its heartbeat and PDOs stop at once, as when its process is killed)
passes when every drive quick-stopped by itself within its consumer heartbeat time plus one cycle
of the master's last frame.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from ..emulator.bench import EmulatedBench
from ..emulator.faults import KINDS, REALTIME_ONLY, fault_for
from ..hardware.config import BenchConfig
from ..hardware.epos2 import DriveError
from ..hardware.station import CanIo
from ..physics.kinematics import Geometry, nut_travel
from .runner import read_log, run_bench

__all__ = ["KINDS", "REALTIME_ONLY", "Episode", "run_episode"]


@dataclasses.dataclass
class Episode:
    kind: str
    t_fault: float
    passed: bool
    detected: float | None
    safe: float | None
    stopped_by: str
    problems: list


def run_episode(kind: str, seed: int = 0, bench_path="hardware/bench.yaml", duration: float = 1.0,
                mode: str = "ftic+dob", workdir=None, realtime: bool = False) -> Episode:

    rng = np.random.default_rng(seed)
    t_fault = float(rng.uniform(0.2, 0.6))
    if kind == "sdo_timeout":   # the drives stop answering SDO before configuration: a clean refusal
        bench = BenchConfig.load(bench_path)
        emulator = EmulatedBench(bench)
        emulator.inject(sdo_silent=True)
        network = emulator.connect_master()
        sent = []
        network.bus.send = lambda msg, *a, _send=network.bus.send, **k: (sent.append(msg.arbitration_id), _send(msg, *a, **k))
        try:
            CanIo(bench, network, (0.5, 0.5))
            problems = ["started without SDO answers"]
        except DriveError:
            problems = [f"sent a PDO or SYNC: 0x{c:X}" for c in sent if c == 0x80 or 0x180 <= c < 0x580]
        finally:
            network.disconnect()
            emulator.close()
        return Episode(kind, 0.0, not problems, 0.0, 0.0, "refused to start", problems)

    change = fault_for(kind, rng)
    if kind == "following_error":   # a jammed nut is found once the commands have run 15 mm ahead of it
        duration = max(duration, 6.0)
    workdir = Path(workdir or tempfile.mkdtemp())
    log = workdir / f"episode_{kind}_{seed}.csv"

    if kind in REALTIME_ONLY and not realtime:
        raise ValueError(f"{kind} needs the drives' own clock: run it with realtime=True")
    seen = {}

    def inject(t, io):
        seen["emulator"] = io.peer
        if kind == "heartbeat_loss" and getattr(io, "_injected", False):
            seen["beats"] = {d.name: f"heartbeat age {d.heartbeat_age(io.bench.period):.3f} s" for d in io.drives}
        if t >= t_fault and not getattr(io, "_injected", False):
            io._injected = True
            if kind == "interrupt":
                raise KeyboardInterrupt
            if kind == "master_loss":    # nothing more leaves the master: no heartbeat, no PDO, no SYNC
                io.network.bus.send = lambda *args, **kwargs: None
                return
            io.peer.inject(**change)

    # the runner checks its hook every 50 ms; round the fault time onto that grid
    t_fault = float(np.ceil(t_fault / 0.05 - 1e-9) * 0.05)
    result = run_bench(bench_path, "sim_sine_0.1hz_30mm", mode, emulate=True, realtime=realtime, duration=duration,
                       log_path=log, on_cycle=inject)
    problems = []
    if kind == "master_loss":
        return _master_loss_episode(kind, t_fault, result, seen.get("emulator"), BenchConfig.load(bench_path))
    try:
        data = read_log(log)
        t = np.atleast_1d(data["time"])
    except Exception as err:  # noqa: BLE001 - an unreadable log is the failure being checked
        return Episode(kind, t_fault, False, None, None, result.stopped_by, [f"unreadable log: {err}"])
    bench = BenchConfig.load(bench_path)
    period = bench.period
    if t.size == 0:
        return Episode(kind, t_fault, False, None, None, result.stopped_by, [f"no sample logged: {result.stopped_by}"])
    if t.size < 2 or not np.allclose(np.diff(t), period, atol=1e-6) or abs(t[0]) > 1e-9:
        problems.append("log rows are not evenly spaced from t = 0")
    q = np.column_stack([data["q_cmd_1"], data["q_cmd_2"]])
    lo, hi = nut_travel(Geometry.default(), margin=0.0)
    if np.any(~np.isfinite(q)) or np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        problems.append("a command left the nut travel")
    if np.any(np.abs(np.diff(q, axis=0)) > bench.limits.max_nut_speed * period * (1 + 1e-6) + 1e-9):
        problems.append("a command step exceeded the drives' speed limit")
    flagged = ((data["station_status"].astype(int) != 0) | (data["safety_reason"].astype(int) != 0))
    after = t >= t_fault - 1e-9
    detected = float(t[after & flagged][0]) if np.any(after & flagged) else None
    safe_rows = after & (data["safety_mode"] > 0)
    safe = float(t[safe_rows][0]) if np.any(safe_rows) else None
    stopped = result.stopped_by != "end"
    if detected is None and result.stopped_by.startswith("fault") and t[-1] >= t_fault - 1e-9:
        # the runner read the fault off the station between two log rows and stopped: its orderly stop,
        # at the last row, is the detection and the safe state
        detected = safe = float(t[-1])
    if kind == "interrupt":
        detected = safe = float(t[-1])
        if result.cause != "interrupt":
            problems.append(f"interrupt not honoured: {result.stopped_by}")
    elif detected is not None:
        if safe is None and stopped:
            safe = float(t[-1])
        if safe is None or safe - detected > 0.05 + 1e-9:
            problems.append(f"safe state {safe} more than 50 ms after detection at {detected:.3f}")
    elif kind == "delayed_frames" and change["delay_cycles"] * period <= bench.limits.stale_timeout:
        pass   # a short, steady delay is latency, not a fault: no sequence number on a PDO shows it
    elif kind not in ("lost_some_frames",):
        problems.append(f"fault never detected (injected {change} at {t_fault:.2f} s; log to {t[-1]:.3f} s, "
                        f"{result.stopped_by}; emulator {seen.get('beats', '')})")
    if stopped and abs(t[-1] - result.t[-1]) > 1e-9:
        problems.append("log incomplete at the stop")
    return Episode(kind, t_fault, not problems, detected, safe, result.stopped_by, problems)


def _master_loss_episode(kind, t_fault, result, emulator, bench) -> Episode:
    """Every drive quick-stopped on its own, within its consumer time plus one cycle of the master's last frame."""
    problems = []
    limit = bench.drives.consumer_heartbeat_ms * 1e-3 + bench.period
    reactions = []
    if emulator is None or emulator.last_master_frame is None:
        return Episode(kind, t_fault, False, None, None, result.stopped_by,
                       [f"the run never reached the fault: {result.stopped_by}"])
    for node, drive in emulator.drives.items():
        if drive.quick_stop_at is None or drive.master_lost_at is None:
            problems.append(f"node {node} never quick-stopped ({drive.state.value})")
            continue
        reactions.append(drive.quick_stop_at - emulator.last_master_frame)
        if reactions[-1] > limit + 1e-6:
            problems.append(f"node {node} quick-stopped {1e3 * reactions[-1]:.1f} ms after the master's last frame "
                            f"(limit {1e3 * limit:.1f} ms)")
    worst = max(reactions) if reactions else None
    return Episode(kind, t_fault, not problems, worst, worst, result.stopped_by, problems)
