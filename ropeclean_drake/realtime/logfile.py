"""The bench log as a file: its columns (``LOG_COLUMNS``, ``COLUMN_HELP``), whole (``read_log``,
``log_comments``, ``log_settings``, ``drive_lines``) or as it grows (``LogTail``, which the front panel
reads a few times a second). Plain Python and numpy, no Drake: the panel's process imports it alone."""

from __future__ import annotations

import csv
import json

import numpy as np

from ..status import Status

LOG_COLUMNS = ["time", "wall_time", "lateness", "q_cmd_1", "q_cmd_2", "q_1", "q_2", "force_1", "force_2",
               "ir_1", "ir_2", "ir_3", "ir_4", "station_status", "controller_status", "safety_mode", "safety_reason",
               "station_status_names", "safety_mode_name", "safety_reason_names"]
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


METRICS_FROM = 1.0         # s: the force metrics leave out the first second (the start transient)
SETTINGS = "settings "     # comment line: the run's settings as JSON (``log_settings``)
DRIVES = "drives "         # comment line: each drive's CiA 402 state and last EMCY as JSON, at a change


def _comment_json(comments, prefix):
    out = []
    for line in comments:
        if line.startswith(prefix):
            try:
                out.append(json.loads(line[len(prefix):]))
            except json.JSONDecodeError:
                pass
    return out


def log_settings(path_or_comments) -> dict:
    """The run's settings from its ``# settings {...}`` line (a log path, or its comment lines);
    {} for a log without one."""
    comments = log_comments(path_or_comments) if not isinstance(path_or_comments, list) else path_or_comments
    found = _comment_json(comments, SETTINGS)
    return found[0] if found else {}


def drive_lines(comments) -> list[dict]:
    """The drives' states in the order they were logged: {"t": s, name: {"state", "emcy"}, ...}."""
    return _comment_json(comments, DRIVES)


class LogTail:
    """Reads a log as it grows: each ``read()`` returns the rows (column name -> list) and comment
    lines (without '# ') completed since the last call; the header's columns are taken from the
    file. A line still being written is kept for the next call."""

    def __init__(self, path):
        self.path = path
        self.offset = 0
        self.partial = ""
        self.columns = None
        self.header = []          # the comment lines before the column row
        self.text_columns = set()

    def read(self):
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self.offset)
                chunk = handle.read()
        except FileNotFoundError:
            return {}, []
        self.offset += len(chunk)
        lines = (self.partial + chunk.decode("utf-8", "replace")).split("\n")
        self.partial = lines.pop()
        rows, comments = [], []
        for line in lines:
            if line.startswith("#"):
                (comments if self.columns is not None else self.header).append(line[2:])
            elif self.columns is None:
                self.columns = next(csv.reader([line]))
                self.text_columns = {name for name in self.columns if name.endswith(("_names", "_name"))}
            elif line:
                rows.append(next(csv.reader([line])))
        out = {}
        if self.columns is not None and rows:
            for i, name in enumerate(self.columns):
                values = [r[i] if i < len(r) else "" for r in rows]
                out[name] = values if name in self.text_columns else [_number(v) for v in values]
        return out, comments


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")
