"""The front panel's plots and status, shared by the live panel (``panel_app``) and the run report
(``run_report``): both pads' force against the reference and the limit, the nut positions and
commands within the nut travel, the IR distances against the obstacle distance, the loop's
lateness against its period; the supervisor, the station, the drives' CiA 402 states and last
EMCY, the deadline misses and the stop, as HTML. Bokeh figures on one ``ColumnDataSource``.

``plot_columns`` takes either log: the bench log (``SampleLog``) or the time series of
``ropeclean simulate --csv``."""

from __future__ import annotations

import html

import numpy as np

from ..status import Status
from .logfile import METRICS_FROM, SAFETY_MODES, drive_lines

PLOTTED = ["time", "force_1", "force_2", "q_1", "q_2", "q_cmd_1", "q_cmd_2", "ir_1", "ir_2", "ir_3", "ir_4",
           "lateness_ms", "wall_offset_mm"]
SIMULATION_COLUMNS = {"time_s": "time", "force_1_N": "force_1", "force_2_N": "force_2", "q_cmd_1_m": "q_cmd_1",
                      "q_cmd_2_m": "q_cmd_2"}   # ``simulate --csv``: the true force and the commands
PAD_COLORS = ("#d62728", "#1f77b4")             # pad 1 red, pad 2 blue (the report's page test looks for them)
IR_COLORS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2")
MAX_POINTS = 20_000                              # per series in a report: a long run is thinned to this


def plot_columns(data: dict) -> dict:
    """The plotted columns (``PLOTTED``: s, N, m, ms, mm) of a log's columns (``logfile.read_log``
    or one ``LogTail.read``), NaN where the log has none."""
    data = {SIMULATION_COLUMNS.get(k, k): v for k, v in data.items()}
    n = len(data.get("time", ()))
    out = {}
    for name in PLOTTED:
        source = {"lateness_ms": "lateness", "wall_offset_mm": "wall_offset_m"}.get(name, name)
        scale = 1e3 if name.endswith(("_ms", "_mm")) else 1.0
        values = data.get(source)
        out[name] = scale * np.asarray(values, float) if values is not None else np.full(n, np.nan)
    return out


def every(columns: dict, k: int, start: int = 0) -> dict:
    """Samples ``start``, ``start + k``, ...; the lateness of each keeps the worst of its stretch
    (up to the next kept sample), so that a miss still shows."""
    keep = np.arange(start, len(columns["time"]), k)
    out = {name: np.asarray(values)[keep] for name, values in columns.items()}
    if keep.size:
        late = np.asarray(columns["lateness_ms"], float)
        worst = np.maximum.reduceat(np.where(np.isfinite(late), late, -np.inf), keep)
        out["lateness_ms"] = np.where(np.isfinite(worst), worst, np.nan)
    return out


def thin(columns: dict, max_points: int) -> dict:
    """``every`` k-th sample, so that at most ``max_points`` remain."""
    n = len(columns["time"])
    return every(columns, int(np.ceil(n / max_points))) if n > max_points else columns


def figures(source, settings: dict):
    """The four plots on ``source`` (a ``ColumnDataSource`` of ``PLOTTED``), with the reference,
    the limits and the period of ``settings`` (the log's ``# settings`` line) drawn as lines."""
    from bokeh.models import Span
    from bokeh.plotting import figure

    def plot(title, unit, x_range=None):
        shared = {"x_range": x_range} if x_range is not None else {}
        fig = figure(title=title, height=230, sizing_mode="stretch_width", x_axis_label="bench time (s)",
                     y_axis_label=unit, tools="pan,xwheel_zoom,box_zoom,reset,save", **shared)
        fig.toolbar.logo = None
        return fig

    def level(fig, value, color="#555555", dash="dashed"):
        if value is not None and np.isfinite(value):
            fig.add_layout(Span(location=float(value), dimension="width", line_color=color, line_dash=dash,
                                line_width=1.5))

    force = plot("Pad forces; the reference (black) and the supervisor's limit (orange)", "N")
    force.name = "force_plot"
    for side, color in enumerate(PAD_COLORS, 1):
        force.line("time", f"force_{side}", source=source, color=color, line_width=2, legend_label=f"pad {side}")
    level(force, settings.get("force_reference"), "#000000")
    level(force, settings.get("force_limit"), "#ff7f0e")
    travel = settings.get("nut_travel")
    nuts = plot("Nut positions (solid) and commands (dashed)" + (
        f"; travel {1e3 * min(travel[0]):.1f} to {1e3 * max(travel[1]):.1f} mm (orange)" if travel else ""), "m", force.x_range)
    for side, color in enumerate(PAD_COLORS, 1):
        nuts.line("time", f"q_{side}", source=source, color=color, line_width=2, legend_label=f"nut {side}")
        nuts.line("time", f"q_cmd_{side}", source=source, color=color, line_dash="dashed", legend_label=f"command {side}")
    for bound in travel or []:
        for value in sorted(set(bound)):
            level(nuts, value, "#ff7f0e")
    data = source.data
    if np.isfinite(np.asarray(data["wall_offset_mm"], float)).any() and \
            not np.isfinite(np.asarray(data["ir_1"], float)).any():     # a simulation's log: the wall it moved
        ir = plot("Wall offset toward the unit", "mm", force.x_range)
        ir.line("time", "wall_offset_mm", source=source, color="#7f7f7f", line_width=1.5, legend_label="wall")
    else:
        ir = plot("IR distances to the wall; the obstacle distance (orange)", "m", force.x_range)
        for k, color in enumerate(IR_COLORS, 1):
            ir.line("time", f"ir_{k}", source=source, color=color, line_width=1.5, legend_label=f"IR {k}")
        level(ir, settings.get("ir_obstacle"), "#ff7f0e")
    for fig in (force, nuts, ir):
        fig.legend.location = "top_left"
        fig.legend.click_policy = "hide"
        fig.legend.orientation = "horizontal"
    if settings.get("realtime") is False or not (settings or np.isfinite(np.asarray(data["lateness_ms"], float)).any()):
        return [force, nuts, ir]          # not paced (a lock-step bench, a simulation's CSV): no deadlines
    late = plot("Lateness of each period; a miss above the orange line", "ms", force.x_range)
    late.line("time", "lateness_ms", source=source, color="#17becf", line_width=1.5)
    rate = settings.get("control_rate")
    level(late, 1e3 / rate if rate else None, "#ff7f0e")
    return [force, nuts, ir, late]


def run_state(comments: list[str], last: dict | None, misses: int, samples: int) -> dict:
    """What the status panel shows: the supervisor's mode and reason and the station's status of
    the ``last`` row, the drives' last logged states, the misses, the stop (from ``comments``)."""
    state = {"misses": misses, "samples": samples}
    if last:
        station = last.get("station_status_names")
        if station is None and last.get("status") is not None:       # a simulation's log: one status code
            station = Status.describe(int(last["status"]))
        state.update(time=last.get("time", last.get("time_s")), station=station)
        if last.get("safety_mode_name") is not None:
            state.update(safety=last["safety_mode_name"], reason=last.get("safety_reason_names"))
    drives = drive_lines(comments)
    if drives:
        state["drives"] = {k: v for k, v in drives[-1].items() if k != "t"}
    for line in comments:
        for key in ("stopped_by", "exit_code", "bench_time"):
            if line.startswith(key + ": "):
                state[key] = line[len(key) + 2:]
    state["events"] = [line[len("event "):] for line in comments if line.startswith("event ")]
    return state


def status_html(state: dict) -> str:
    """The status panel as HTML (values escaped)."""
    e = html.escape

    def cell(text, bad=False):
        return f'<td style="padding:2px 10px;{"color:#c00;font-weight:bold" if bad else ""}">{e(str(text))}</td>'
    rows = []
    if "safety" in state:
        rows.append("<tr><th>supervisor</th>" + cell(state["safety"], state["safety"] not in (None, SAFETY_MODES[0]))
                    + cell(f"cause: {state.get('reason') or 'ok'}") + "</tr>")
    if "station" in state:
        rows.append("<tr><th>station</th>" + cell(state.get("station") or "ok", state.get("station") not in ("ok", "", None))
                    + cell(f"t = {state['time']:.2f} s" if state.get("time") is not None else "") + "</tr>")
    for name, drive in state.get("drives", {}).items():
        rows.append(f"<tr><th>{e(name)}</th>" + cell(drive.get("state"), drive.get("state") != "operation enabled")
                    + cell(f"last EMCY: {drive.get('emcy') or 'none'}", bool(drive.get("emcy"))) + "</tr>")
    samples = state.get("samples", 0)
    if state.get("misses") is not None:
        share = f" ({100 * state['misses'] / samples:.2f} %)" if samples else ""
        rows.append("<tr><th>deadline misses</th>" + cell(f"{state['misses']} of {samples}{share}", state["misses"] > 0)
                    + cell("") + "</tr>")
    if "stopped_by" in state:
        rows.append("<tr><th>stopped by</th>" + cell(state["stopped_by"], state["stopped_by"] != "end")
                    + cell(f"exit code {state.get('exit_code', '?')}") + "</tr>")
    events = "".join(f"<li>{e(text)}</li>" for text in state.get("events", [])[-8:])
    return (f'<table style="font-family:sans-serif;font-size:14px">{"".join(rows)}</table>'
            + (f'<p style="font-family:sans-serif;margin:4px 0">events:</p><ul style="margin:0">{events}</ul>'
               if events else ""))


def log_metrics(columns: dict, period: float | None) -> dict:
    """The run's figures: force STD and max-min of both pads together (from ``METRICS_FROM``, as
    ``ropeclean bench`` prints them), each pad's mean and STD, and for a paced run of ``period`` s
    the deadline misses (lateness above one period, as ``SampleLog`` counts them) and the
    lateness p99."""
    t = columns["time"]
    keep = t >= METRICS_FROM
    out = {"samples": int(t.size), "bench time (s)": float(t[-1]) if t.size else 0.0}
    both = np.column_stack([columns["force_1"], columns["force_2"]])[keep]
    if both.size and np.isfinite(both).any():
        out[f"force STD from {METRICS_FROM:g} s (N)"] = float(np.nanstd(both))
        out[f"force max-min from {METRICS_FROM:g} s (N)"] = float(np.nanmax(both) - np.nanmin(both))
        for side in (1, 2):
            f = both[:, side - 1]
            if np.isfinite(f).any():
                out[f"pad {side} mean (N)"] = float(np.nanmean(f))
                out[f"pad {side} STD (N)"] = float(np.nanstd(f))
    late = columns["lateness_ms"]
    if period and np.isfinite(late).any():
        out["deadline misses"] = int(np.sum(late > 1e3 * period))
        out["lateness p99 (ms)"] = float(np.nanpercentile(late, 99))
    return out
