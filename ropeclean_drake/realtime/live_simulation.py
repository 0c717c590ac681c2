"""``ropeclean simulate --panel``: a simulated run paced at real time (or a stated factor) that writes
the bench's log as it goes (``SampleLog``, wired as the bench wires it), so that the front panel
follows a simulation as it follows the bench, and ``ropeclean report`` reads either.

Ctrl-C, SIGTERM and the panel's Stop (``PANEL_SIGNAL``) end the run; the log is closed with its
stop lines and the exit code of the bench's table (``runner.EXIT_CODES``: 3 interrupted)."""

from __future__ import annotations

import dataclasses
import json
import signal
import threading
import time
from pathlib import Path

from ..scenarios.runner import run_config, run_scenario
from .logfile import SETTINGS
from .panel import PANEL_SIGNAL
from .runner import EXIT_CODES, BenchInterrupt, run_settings, stop_on_signal
from .samplelog import SampleLog, connect_sample_log


@dataclasses.dataclass
class LiveRun:
    result: object          # ``scenarios.Result``, None when the run was stopped
    log: Path
    stopped_by: str
    exit_code: int


def run_live(scenario, mode: str, plant: str, log_path, controller_overrides=None, supervised: bool = False,
             meshcat=None, pace: float = 1.0, on_log=None, extra_settings=None) -> LiveRun:
    """``run_scenario`` at ``pace`` times real time with the bench's log written to ``log_path`` as
    it runs; ``on_log(path)`` once the log is open (``Panel.follow``)."""
    if not pace > 0:
        raise ValueError(f"the pace must be a positive factor of real time, got {pace}")
    run = run_config(scenario, mode, plant, controller_overrides, None, supervised)
    period = run.station.control_period
    log_path = Path(log_path)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = SampleLog(log_path, period, realtime=pace == 1.0,
                    title=f"{run.scenario.name}, {run.mode}, simulated {plant}, {1 / period:g} Hz, {pace:g}x real time")
    settings = run_settings(run, f"simulated {plant}", pace == 1.0, run.scenario.duration, 1.0 / period)
    log.note(SETTINGS + json.dumps({**settings, "pace": pace, **(extra_settings or {})}))
    if on_log is not None:
        on_log(log_path)
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, PANEL_SIGNAL):
            handlers[sig] = signal.signal(sig, stop_on_signal)
    result, stopped_by, start = None, "end", time.perf_counter()
    try:
        result = run_scenario(run, meshcat=meshcat, realtime=pace,
                              extra=lambda builder, station, controller, supervisor:
                              connect_sample_log(builder, log, station, controller, supervisor))
    except (BenchInterrupt, KeyboardInterrupt) as err:
        stopped_by = f"interrupt ({err.args[0]})" if err.args else "interrupt"
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
        cause = stopped_by.split(" ")[0]
        code = EXIT_CODES.get(cause, 1)
        bench_time = log.rows * period
        log.close_run(stopped_by, bench_time, run.scenario.duration, time.perf_counter() - start, code, cause)
    return LiveRun(result, log_path, stopped_by, code)
