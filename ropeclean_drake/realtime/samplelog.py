"""The bench log: one CSV row per control period (``SampleLog``), a commented header that explains
every column and the status codes, events and the stop as ``#`` lines; ``logfile`` reads it back
(``pandas.read_csv(path, comment="#")`` does too)."""

from __future__ import annotations

import csv
import time
from pathlib import Path

from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from ..status import Status
from .logfile import COLUMN_HELP, LOG_COLUMNS, SAFETY_MODES, log_comments, read_log  # noqa: F401 - the log's names, kept here too

INPUTS = (("q_cmd", 2), ("q", 2), ("force", 2), ("ir", 4), ("station_status", 1), ("controller_status", 1),
          ("safety_mode", 1), ("safety_reason", 1))


class SampleLog(LeafSystem):
    """Writes one CSV row per control period; tracks lateness against the wall clock."""

    def __init__(self, path: Path, period: float, realtime: bool, title: str = ""):
        super().__init__()
        self.period = period
        self.realtime = realtime
        self.file = open(path, "w", newline="")
        self.file.write(f"# ropeclean bench log{': ' + title if title else ''}\n# columns:\n")
        for name, text in COLUMN_HELP.items():
            self.file.write(f"#   {name}: {text}\n")
        self.writer = csv.writer(self.file)
        self.writer.writerow(LOG_COLUMNS)
        self.file.flush()
        self.events = []
        self._last_codes = None
        self.rows = 0
        self.misses = 0
        self.lateness = []
        self.start = None
        self._inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in INPUTS}
        self.DeclarePeriodicPublishEvent(period, 0.0, self.Write)

    def Write(self, context):
        now = time.perf_counter()
        if self.start is None:
            self.start = now - context.get_time()
        late = (now - self.start) - context.get_time()
        if self.realtime:
            self.lateness.append(late)
            if late > self.period:
                self.misses += 1
        values = [self._inputs[n].Eval(context) for n, _ in INPUTS]
        station, mode, reason = (int(self._inputs[n].Eval(context)[0]) for n in ("station_status", "safety_mode",
                                                                                  "safety_reason"))
        names = [Status.describe(station), SAFETY_MODES.get(mode, str(mode)), Status.describe(reason)]
        self.writer.writerow([f"{context.get_time():.6f}", f"{now - self.start:.6f}", f"{late:.6f}",
                              *(f"{v:.7g}" for arr in values for v in arr), *names])
        if (station, mode, reason) != self._last_codes:
            if self._last_codes is not None or (station, mode, reason) != (0, 0, 0):
                event = (f"t = {context.get_time():.3f} s: safety {names[1]} (cause: {names[2]}), "
                         f"station {names[0]}")
                self.events.append(event)
                self.note(f"event {event}")
            self._last_codes = (station, mode, reason)
        self.rows += 1
        if self.rows % max(1, int(0.1 / self.period)) == 0:
            self.file.flush()

    def pace(self, window: float) -> float:
        """Bench time over wall time in the last ``window`` s of bench time (1: real time; below 1
        the loop is falling behind; inf before there are two samples or when not paced)."""
        k = min(len(self.lateness) - 1, int(round(window / self.period)))
        if k < 1:
            return float("inf")
        span = k * self.period
        return span / max(span + self.lateness[-1] - self.lateness[-1 - k], 1e-9)

    def note(self, text: str):
        """A comment line in the log (events, the stop)."""
        if not self.file.closed:
            self.file.write(f"# {text}\n")

    def close_run(self, stopped_by: str, bench_time: float, duration: float, wall: float, exit_code: int, cause: str):
        """The lines that end every run's log (what stopped it, the bench time reached, the exit
        code: the front panel and the report read them), then ``close``."""
        self.note(f"stopped_by: {stopped_by}")
        self.note(f"bench_time: {bench_time:.3f} s of {duration:g} s planned; wall time {wall:.1f} s")
        self.note(f"exit_code: {exit_code} ({cause})")
        self.close()

    def close(self):
        if not self.file.closed:
            self.file.flush()
            self.file.close()


def connect_sample_log(builder, log: SampleLog, station, controller, supervisor=None) -> None:
    """Wire ``log`` (added to ``builder``) to a station, simulated or hardware, by port name: the
    command the station gets (the supervisor's, when there is one), the measurements, the status
    codes. A run without a supervisor logs mode 0 (run) and no reason."""
    builder.AddNamedSystem("sample_log", log)
    if supervisor is not None:
        ports = supervisor.command_port, supervisor.mode_port, supervisor.reason_port
    else:
        zero = builder.AddNamedSystem("log_no_supervisor", ConstantVectorSource([0.0])).get_output_port()
        ports = controller.GetOutputPort("ball_screw.position_command"), zero, zero
    for port, name in zip(ports, ("q_cmd", "safety_mode", "safety_reason")):
        builder.Connect(port, log.GetInputPort(name))
    for port, name in (("ball_screw.position_measured", "q"), ("load_cell.force_measured", "force"),
                       ("ir.distance_measured", "ir"), ("station.status", "station_status")):
        builder.Connect(station.GetOutputPort(port), log.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("controller.status"), log.GetInputPort("controller_status"))
