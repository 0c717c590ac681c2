"""``ropeclean report``: a bench or simulation log as one self-contained HTML page, for sharing after
the run: the front panel's plots (``run_figures``), the run's settings, its stop, events and drives,
and its metrics. Every script and style is inline (Bokeh's ``INLINE`` resources): the page opens
offline and asks the network for nothing."""

from __future__ import annotations

import html
from pathlib import Path

from .logfile import log_comments, log_settings, read_log
from .run_figures import MAX_POINTS, log_metrics, plot_columns, run_state, status_html, thin

SAMPLE_LOG = Path(__file__).resolve().parents[1] / "data" / "sample_bench_log.csv"   # 8 s of an emulated bench


def report_html(log_path) -> str:
    """The report page of the log at ``log_path`` (a bench log, or ``simulate --csv``'s time series)."""
    from bokeh.embed import file_html
    from bokeh.layouts import column
    from bokeh.models import ColumnDataSource, Div
    from bokeh.resources import INLINE

    from .run_figures import figures
    log_path = Path(log_path)
    data = read_log(log_path)
    if "time" not in data and "time_s" not in data:
        raise ValueError(f"{log_path}: neither a bench log nor a simulation time series (no time or time_s column)")
    comments = log_comments(log_path)
    settings = log_settings(comments)
    columns = plot_columns(data)
    rate = settings.get("control_rate")
    period = 1.0 / rate if rate and settings.get("realtime", True) else None
    metrics = log_metrics(columns, period)
    last = {name: values[-1] for name, values in data.items() if len(values)} if len(columns["time"]) else None
    state = run_state(comments, last, metrics.get("deadline misses"), metrics["samples"])
    source = ColumnDataSource(thin(columns, MAX_POINTS), name="samples")
    title = settings.get("scenario", log_path.stem)
    heading = (f"<h2 style='font-family:sans-serif'>ropeclean run report: {html.escape(str(title))}</h2>"
               f"<p style='font-family:sans-serif'>log: {html.escape(log_path.name)}</p>")
    parts = [Div(text=heading), Div(text=status_html(state), name="status"),
             Div(text=_table("Settings", settings) + _table("Metrics", metrics), name="tables"),
             *figures(source, settings)]
    return file_html(column(*parts, sizing_mode="stretch_width"), INLINE, title=f"ropeclean report: {title}")


def write_report(log_path, out_dir) -> Path:
    """``report_html`` written to ``out_dir/<log name>.html``; returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    page = out / (Path(log_path).stem + ".html")
    page.write_text(report_html(log_path), encoding="utf-8")
    return page


def _table(title: str, values: dict) -> str:
    def shown(value):
        if isinstance(value, float):
            return f"{value:.4g}"
        if isinstance(value, list):
            return ", ".join(shown(v) for v in value)
        return str(value)
    rows = "".join(f"<tr><th style='text-align:left;padding:1px 12px 1px 0'>{html.escape(str(k))}</th>"
                   f"<td>{html.escape(shown(v))}</td></tr>" for k, v in values.items())
    return (f"<h3 style='font-family:sans-serif;margin:8px 0 2px'>{html.escape(title)}</h3>"
            f"<table style='font-family:sans-serif;font-size:14px'>{rows or '<tr><td>none logged</td></tr>'}</table>")
