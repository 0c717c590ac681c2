"""The bench runner: the controller diagram on the hardware station, paced in real time.

``run_bench`` wires the hardware station (real or emulated), the controller of ``mode`` and the
scenario's force reference and brush speed; paces the Drake ``Simulator`` at real time (or runs
as fast as the emulated bench allows); writes every sample (time, commands, measurements,
status, wall-clock lateness) to a CSV log as it goes, flushed every 0.1 s; counts deadline
misses; and stops in order: retract the unit, then disable the drives.

Stops. The end of the run, Ctrl-C (SIGINT) and SIGTERM (what systemd and ``timeout`` send), at any
moment including start-up, an error, a drive or bus fault: each leads to the same orderly stop
(retract, disable, log closed), and the result carries the cause and an exit code (``EXIT_CODES``).

The log. A commented header explains every column and the status codes; each row carries the
codes and their names; a safety or station status change is written as a ``# event`` line when it
happens; the stop reason, the bench time reached and the exit code close the file (``samplelog``). ``read_log``
reads it back (``pandas.read_csv(path, comment="#")`` does too).
"""

from __future__ import annotations

import dataclasses
import gc
import json
import logging
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from ..config import layered, to_dict
from ..control import ControllerConfig, make_controller
from ..hardware.config import BenchConfig
from ..hardware.pdo import describe_budget
from ..hardware.host_timing import WHAT_TO_TRY
from ..hardware.station import BenchUnreachable, HostTooSlow
from ..physics import kinematics
from ..physics.brush import BrushConfig
from ..safety import SafetyConfig
from ..scenarios import RunConfig, load_scenario
from ..scenarios.runner import closed_loop, commanded_brush_rpm
from ..station import StationConfig, make_station
from ..station.config import HardwareStationConfig
from ..status import Status
from .logfile import DRIVES, METRICS_FROM, SETTINGS
from .panel import PANEL_SIGNAL
from .samplelog import COLUMN_HELP, LOG_COLUMNS, SAFETY_MODES, SampleLog, connect_sample_log, log_comments, read_log  # noqa: F401 - the log's names, kept here too

EXIT_CODES = {"end": 0, "error": 1, "interrupt": 3, "fault": 4, "supervisor": 5, "unreachable": 6, "slow": 7}
SLOW_RUN_AFTER = 0.25     # s of bench time after which a run that keeps falling behind is stopped
SLOW_RUN_PACE = 0.9       # bench time per wall time over the last SLOW_RUN_WINDOW below which it is falling behind
SLOW_RUN_WINDOW = 0.1     # s of bench time
SLOW_RUN_BEHIND = 5       # periods behind its deadline the loop must be too (a start transient it recovers from is not)


class BenchInterrupt(KeyboardInterrupt):
    """SIGINT or SIGTERM received: stop in order."""


def stop_on_signal(signum, frame):
    """SIGINT, SIGTERM and the front panel's Stop (``panel.PANEL_SIGNAL``): stop in order."""
    raise BenchInterrupt("panel Stop" if signum == PANEL_SIGNAL else signal.Signals(signum).name)


class _LogToBenchLog:
    """A ``logging`` handler that writes the libraries' messages (canopen, python-can) into the bench
    log as comment lines, instead of onto the terminal."""

    def __new__(cls, log):

        class Handler(logging.Handler):
            def emit(self, record):
                log.note(f"{record.name} {record.levelname}: {record.getMessage()}")
        return Handler(logging.INFO)


class _Progress(logging.Handler):
    """Bring-up's steps, told to ``progress(text)`` as they start."""

    def __init__(self, progress):
        super().__init__(logging.INFO)
        self.progress = progress

    def emit(self, record):
        self.progress(record.getMessage())


@dataclasses.dataclass
class BenchResult:
    log: Path
    rows: int
    duration: float        # planned, s
    wall_time: float
    misses: int
    lateness: np.ndarray
    stopped_by: str        # "end", "interrupt", "interrupt (SIGTERM)", "error: ...", "fault: ...", "unreachable: ..."
    force: np.ndarray
    t: np.ndarray
    bench_time: float = 0.0   # s of bench time actually run
    events: list = dataclasses.field(default_factory=list)
    supervised: bool = False   # the safety supervisor took over at some point

    @property
    def cause(self) -> str:
        """The stop's kind: a key of ``EXIT_CODES``."""
        kind = self.stopped_by.split(":")[0].split(" ")[0]
        if kind == "slow":
            return "slow"
        if kind == "end" and self.supervised:
            return "supervisor"
        return kind

    @property
    def exit_code(self) -> int:
        """0 completed, 1 error, 3 interrupted (SIGINT/SIGTERM), 4 drive or bus fault, 5 completed but
        the safety supervisor took over, 6 the bench did not answer, 7 the host too slow for the
        control rate (``EXIT_CODES``)."""
        return EXIT_CODES.get(self.cause, 1)


def run_bench(bench_path="hardware/bench.yaml", scenario="sim_sine_0.1hz_30mm", mode="ftic+dob",
              emulate: bool = True, realtime: bool = True, duration: float | None = None,
              log_path="results/bench_log.csv", control_rate: float | None = None, on_cycle=None,
              controller_overrides=None, progress=None, on_log=None) -> BenchResult:
    """Run ``scenario``'s force reference with controller ``mode`` on the bench; see the module doc.
    ``controller_overrides``: a controller design (``control.designs.controller_overrides``: gains,
    dob, smc, a brush schedule) instead of the scenario's gains; the bench's own period, input hold
    and nut-speed limit stay the bench's.

    Configuration mistakes (bad YAML, unknown scenario) raise before anything is opened; from then
    on every outcome, start-up included, returns a ``BenchResult`` with its cause and exit code.
    ``progress(text)`` is told each step of the bring-up as it starts; the drives' own messages
    (what each holds: its regulator gains, its settings) go into the log. ``on_log(path)`` is called
    once the log is open (the front panel follows it from there); SIGUSR1 (the panel's Stop) stops
    as SIGTERM does."""

    bench = BenchConfig.load(bench_path)
    if control_rate is not None:
        bench = dataclasses.replace(bench, control_rate=control_rate)
    scen = load_scenario(scenario)
    run = bench_run_config(bench, scen, mode, emulate, realtime, controller_overrides)   # a bad design is refused here
    duration = scen.duration if duration is None else duration
    log_path = Path(log_path)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = SampleLog(log_path, bench.period, realtime,
                    title=f"{scen.name}, {mode}, {'emulated' if emulate else bench.interface + ' ' + str(bench.channel)}, "
                          f"{bench.control_rate:g} Hz")
    log.note(SETTINGS + json.dumps(run_settings(run, "emulated" if emulate else f"{bench.interface} {bench.channel}",
                                                realtime, duration, bench.control_rate)))
    if on_log is not None:
        on_log(log_path)
    library_log = _LogToBenchLog(log)
    logging.getLogger().addHandler(library_log)
    hardware_log = logging.getLogger("ropeclean_drake.hardware")
    hardware_level = hardware_log.level
    hardware_log.setLevel(logging.INFO)
    steps = _Progress(progress) if progress is not None else None
    if steps is not None:
        logging.getLogger("ropeclean_drake.hardware.bringup").addHandler(steps)
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, PANEL_SIGNAL):
            handlers[sig] = signal.signal(sig, stop_on_signal)
    stopped_by, simulator, started = "end", None, {}
    switch = sys.getswitchinterval()
    if realtime:          # the bus threads (TPDOs, the master's heartbeat) get the interpreter within 1 ms
        sys.setswitchinterval(0.001)
    start = time.perf_counter()
    try:
        simulator, station = _build(run, realtime, log, started)
        io = started["io"]
        t, drives = 0.0, None
        while t < duration - 1e-9:
            t = min(duration, t + 0.05)
            simulator.AdvanceTo(t)
            status = int(station.GetOutputPort("station.status").Eval(station.GetMyContextFromRoot(simulator.get_context()))[0])
            if on_cycle is not None:
                on_cycle(t, io)
            drives = _note_drives(log, t, io, drives)
            pace = log.pace(SLOW_RUN_WINDOW)
            if realtime and t >= SLOW_RUN_AFTER and pace < SLOW_RUN_PACE and \
                    log.lateness[-1] > SLOW_RUN_BEHIND * bench.period:
                stopped_by = (f"slow host: the loop runs at {pace:.0%} of real time, {1e3 * log.lateness[-1]:.0f} ms "
                              f"behind after {t:g} s at {bench.control_rate:g} Hz (load average "
                              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores); {WHAT_TO_TRY}")
                break
            if status & (Status.DRIVE_FAULT | Status.COMMUNICATION):
                trouble = io.fault_report()
                stopped_by = f"fault: {Status.describe(status)}" + (f" ({trouble})" if trouble else "")
                break
    except BenchInterrupt as err:
        stopped_by = f"interrupt ({err.args[0]})"
    except KeyboardInterrupt:
        stopped_by = "interrupt"
    except Exception as err:  # noqa: BLE001 - every error must still stop the unit and close the log
        kind = "unreachable" if isinstance(err, BenchUnreachable) else "slow host" if isinstance(err, HostTooSlow) \
            else "error"
        stopped_by = f"{kind}: {err}"
        if getattr(err, "stop_report", None):        # stopped at bring-up, by the station itself
            log.note(f"stop at bring-up: {err.stop_report}")
        if kind != "slow host":        # the host being too slow is no bug: its one line says it all
            for line in traceback.format_exc().rstrip().splitlines():
                log.note(f"traceback {line}")
    finally:
        for sig in handlers:   # a second signal during the orderly stop is noted, not obeyed
            signal.signal(sig, lambda signum, frame: log.note(f"{signal.Signals(signum).name} ignored during the stop"))
        wall = time.perf_counter() - start
        bench_time = simulator.get_context().get_time() if simulator is not None else 0.0
        io, geom = started.get("io"), started.get("geom")
        try:
            if io is not None:
                report = io.stop(retract_position=kinematics.inverse(geom, geom.x1_min, 0.0))
                log.note(f"stop: retracted to x1_min; {report}")
                _note_drives(log, bench_time, io, None)
        finally:
            if io is not None:
                if io.peer is not None:
                    io.peer.close()
                io.network.disconnect()
            result = BenchResult(log_path, log.rows, duration, wall, log.misses, np.asarray(log.lateness),
                                 stopped_by, np.zeros((0, 2)), np.zeros(0), bench_time, list(log.events),
                                 any("safety retract" in e or "safety return" in e for e in log.events))
            log.close_run(stopped_by, bench_time, duration, wall, result.exit_code, result.cause)
            logging.getLogger().removeHandler(library_log)
            hardware_log.setLevel(hardware_level)
            if steps is not None:
                logging.getLogger("ropeclean_drake.hardware.bringup").removeHandler(steps)
            for sig, old in handlers.items():
                signal.signal(sig, old)
            sys.setswitchinterval(switch)
            gc.unfreeze()
    data = read_log(log_path)
    if data.get("time") is not None and data["time"].size:
        result.force = np.column_stack([data["force_1"], data["force_2"]])
        result.t = data["time"]
    return result


def _note_drives(log, t: float, io, last):
    """A ``# drives {...}`` line when a drive's CiA 402 state or last EMCY changed since ``last``
    (every state, every drive); returns what it saw."""
    seen = {d.name: {"state": d.state.value, "emcy": f"0x{d.emcy[-1][0]:04X} {d.emcy[-1][1]}" if d.emcy else None}
            for d in io.drives}
    if seen != last:
        log.note(DRIVES + json.dumps({"t": round(t, 4), **seen}))
    return seen


def run_settings(run: RunConfig, station: str, realtime: bool, duration: float, control_rate: float) -> dict:
    """The run's settings as logged (``# settings {...}``): what the panel and the report show.
    ``station``: what ran it ("emulated", the bus, "simulated multibody")."""
    low, high = kinematics.nut_travel(run.station.load_geometry())
    scen = run.scenario
    safety = run.safety or SafetyConfig(force_reference=scen.force_reference)
    return {"scenario": scen.name, "mode": run.controller.mode, "controller": describe_controller(run.controller),
            "bench": station, "realtime": realtime,
            "control_rate": control_rate, "duration": duration, "force_reference": scen.force_reference,
            "force_limit": safety.force_limit, "nut_travel": [list(low), list(high)],
            "ir_obstacle": safety.ir_obstacle, "metrics_from": METRICS_FROM}


def bench_controller(scen, mode: str, bench, controller_overrides=None) -> ControllerConfig:
    """The ``ControllerConfig`` the bench runs: the design given (or the scenario's gains) in
    ``mode``, built for the scenario's commanded brush speed (its stage, if it has a schedule), at
    the bench's period, holding its last input, within the bench's nut-speed limit."""
    design = layered(ControllerConfig(gains=scen.gains), controller_overrides, "controller")
    return dataclasses.replace(design, mode=mode, control_period=bench.period, hold_input=True,
                               max_nut_speed=bench.limits.max_nut_speed,
                               brush_rpm=commanded_brush_rpm(scen, BrushConfig(scen.brush)))


def bench_run_config(bench, scen, mode: str, emulate: bool, realtime: bool, controller_overrides=None) -> RunConfig:
    """The bench's ``RunConfig``, built once: the hardware station on ``bench`` (emulated, in real
    time or lock-step, when asked), ``bench_controller`` and the supervisor within the bench's limits."""
    station = StationConfig(kind="hardware", initial_force=scen.force_reference, brush=BrushConfig(preset=scen.brush),
                            hardware=HardwareStationConfig(
                                bench=bench, emulate=emulate,
                                emulated_wall=[to_dict(c) for c in scen.wall] if emulate else None,
                                emulated_clock="wall" if realtime else "sync"))
    safety = SafetyConfig(force_reference=scen.force_reference, force_factor=bench.limits.force_factor,
                          load_cell_capacity=bench.load_cells.capacity,
                          ir_obstacle=bench.limits.ir_obstacle, max_nut_speed=bench.limits.max_nut_speed)
    return RunConfig(scen, station, bench_controller(scen, mode, bench, controller_overrides), safety)


def describe_controller(config) -> str:
    """One log line: the mode, the DOB and SMC settings in force, and the brush speed that chose them."""
    run = config.scheduled()
    gains = run.impedance_gains()
    text = f"controller {run.mode}: gains kp {gains.kp:.3g}, ki {gains.ki:.3g}"
    if "dob" in run.mode:
        text += f", DOB {run.dob.kind} {run.dob.cutoff_hz:.3g} Hz"
    if "smc" in run.mode:
        text += f", SMC Ks {run.smc.switching_gain * 1e3:.3g} mm, layer {run.smc.layer:.3g} N" + (" (sign law)" if run.smc.kind == "thesis" else "")
    if config.brush_schedule:
        text += f" (brush schedule at {config.brush_rpm:g} rpm)"
    return text


def _build(run: RunConfig, realtime: bool, log, started: dict):
    """Start-up: the station (drives brought up), controller, supervisor and log in one Simulator.

    ``started`` receives ``io`` and ``geom`` as soon as the drives are up, so that an interrupt or
    an error later in start-up still stops them in order."""
    if realtime:      # a full collection of a big heap stalls every thread (the master's heartbeat too)
        gc.collect()
        gc.freeze()
    scen, station_config, design = run.scenario, run.station, run.controller
    builder = DiagramBuilder()
    # the controller first: once the drives are up, they watch the master's heartbeat
    controller = builder.AddNamedSystem("controller", make_controller(design))
    log.note(describe_controller(design))
    station = builder.AddNamedSystem("station", make_station(station_config))
    io = station.GetSubsystemByName("can_io")
    log.note(describe_budget(io.budget))
    started["io"], started["geom"] = io, station_config.load_geometry()   # from here on, stop in order
    supervisor = closed_loop(builder, station, controller, scen, station_config, safety=run.safety)
    connect_sample_log(builder, log, station, controller, supervisor)   # the command the drives get: the supervisor's
    simulator = Simulator(builder.Build())
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    simulator.Initialize()
    return simulator, station
