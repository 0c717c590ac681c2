"""The bench log: one CSV row per control period (``SampleLog``), a commented header that explains
every column and the status codes, events and the stop as ``#`` lines; ``read_log`` and
``log_comments`` read it back (``pandas.read_csv(path, comment="#")`` does too)."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from ..status import Status

LOG_COLUMNS = ["time", "wall_time", "lateness", "q_cmd_1", "q_cmd_2", "q_1", "q_2", "force_1", "force_2",
               "ir_1", "ir_2", "ir_3", "ir_4", "station_status", "controller_status", "safety_mode", "safety_reason",
               "station_status_names", "safety_mode_name", "safety_reason_names"]
INPUTS = (("q_cmd", 2), ("q", 2), ("force", 2), ("ir", 4), ("station_status", 1), ("controller_status", 1),
          ("safety_mode", 1), ("safety_reason", 1))
COLUMN_HELP = {
    "time": "bench time of the sample, s (control periods since the start)",
    "wall_time": "wall-clock time since the start, s",
    "lateness": "wall_time - time, s (positive: behind the deadline; > one period counts as a miss)",
    "q_cmd_1, q_cmd_2": "nut position commands sent to the drives (after the safety supervisor), m",
    "q_1, q_2": "nut positions measured by the drives' encoders, m",
    "force_1, force_2": "load-cell forces, N (compression positive; NaN = no valid reading)",
    "ir_1 .. ir_4": "IR distances to the wall, m (NaN outside the sensor's valid range)",
    "station_status, controller_status": "bit codes of station.Status: " + ", ".join(
        f"{int(f)} {f.name.lower()}" for f in Status if f) + "; 0 ok",
    "safety_mode": "safety supervisor: 0 run, 1 retract, 2 return",
    "safety_reason": "what made the supervisor take over, station.Status bits (0: nothing)",
    "station_status_names, safety_mode_name, safety_reason_names": "the same codes by name",
}
SAFETY_MODES = {0: "run", 1: "retract", 2: "return"}

def read_log(path) -> dict:
    """The columns of a bench log (comment lines skipped): float arrays, names as strings."""
    with open(path, newline="") as handle:
        rows = [r for r in csv.reader(line for line in handle if not line.startswith("#"))]
    if not rows:
        raise ValueError(f"{path}: no header")
    header, body = rows[0], rows[1:]
    out = {}
    for i, name in enumerate(header):
        column = [r[i] for r in body]
        try:
            out[name] = np.array(column, float)
        except ValueError:
            out[name] = np.array(column, str)
    return out


def log_comments(path) -> list[str]:
    """The comment lines of a bench log after its header (events and the stop), without '# '."""
    with open(path) as handle:
        lines = handle.read().splitlines()
    first = next((i for i, line in enumerate(lines) if not line.startswith("#")), len(lines))
    return [line[2:] for line in lines[first:] if line.startswith("#")]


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

    def close(self):
        if not self.file.closed:
            self.file.flush()
            self.file.close()
