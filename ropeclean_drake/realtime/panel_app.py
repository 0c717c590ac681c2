"""The front panel's page: a Bokeh server (in the process ``panel.Panel`` starts) that follows the
run's log (``logfile.LogTail``) every ``READ_MS`` and streams what is new to every open page
(``ColumnDataSource.stream``): the plots and status of ``run_figures``, the log's last notes, and
the Stop button, which needs the run's token."""

from __future__ import annotations

import hmac
import html
import os
import queue
import signal
import sys
import threading
from functools import partial

import numpy as np

from .logfile import LogTail, log_settings
from .panel import HOST, PAGE_NICENESS, PANEL_SIGNAL, TOKEN_VARIABLE
from .run_figures import PLOTTED, every, plot_columns, run_state, status_html

READ_MS = 200             # the log is read this often
UPDATE_MS = 500           # an open page is updated this often
DISPLAY_RATE = 25.0       # samples a second kept for the plots (the misses count every sample)
WINDOW = 30.0             # s of the run a page shows (older samples roll out)
NOTES = 6                 # the log's last notes shown


class Feed:
    """The run as the log tells it so far: the plotted samples (thinned to ``DISPLAY_RATE``, the
    lateness keeping each stretch's worst), every sample's deadline miss, the comment lines."""

    def __init__(self):
        self.tail = None
        self.reset()

    def reset(self):
        self.settings, self.comments, self.last = {}, [], None
        self.columns = {name: np.zeros(0) for name in PLOTTED}
        self.first = 0            # the number of thinned samples rolled out before ``columns``
        self.samples = self.misses = 0
        self.k, self.period = 1, None
        self.current = run_state([], None, 0, 0)

    def follow(self, path):
        self.reset()
        self.tail = LogTail(path)

    @property
    def count(self) -> int:
        return self.first + len(self.columns["time"])

    def read(self):
        if self.tail is None:
            return
        data, comments = self.tail.read()
        if data or comments:
            self._read(data, comments)
            self.current = run_state(self.comments, self.last, self.misses, self.samples)

    def _read(self, data, comments):
        self.comments += comments
        if not self.settings and comments:
            self.settings = log_settings(self.comments)
            rate = self.settings.get("control_rate")
            if rate:
                self.k = max(1, int(round(rate / DISPLAY_RATE)))
                self.period = 1.0 / rate if self.settings.get("realtime", True) else None
        if not data:
            return
        n = len(data["time"])
        plot = plot_columns(data)
        if self.period:
            self.misses += int(np.sum(plot["lateness_ms"] > 1e3 * self.period))
        start = (-self.samples) % self.k       # keep the samples whose index in the run is a multiple of k
        self.samples += n
        self.last = {name: values[-1] for name, values in data.items()}
        thinned = every(plot, self.k, start)
        for name in PLOTTED:
            self.columns[name] = np.concatenate([self.columns[name], thinned[name]])
        over = len(self.columns["time"]) - int(WINDOW * DISPLAY_RATE)
        if over > 0:
            self.columns = {name: values[over:] for name, values in self.columns.items()}
            self.first += over

    def since(self, cursor: int):
        """The samples after the first ``cursor`` (those rolled out are skipped) and the new cursor."""
        offset = max(0, cursor - self.first)
        return {name: values[offset:] for name, values in self.columns.items()}, self.count

    def state(self) -> dict:
        """What the status panel shows (``run_figures.run_state``), as of the last read: computed
        once a read, whichever number of pages are open."""
        return self.current


def serve(port: int, token: str, bench_pid: int, meshcat_url=None, commands=sys.stdin, answers=sys.stdout):
    """The panel's process: serve the page on ``HOST``:``port``; take ``follow PATH`` and ``close``
    lines from ``commands``; end at ``close``, when ``commands`` ends or the run's process ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the run's to take: its stop is then shown here
    try:
        os.nice(PAGE_NICENESS)                      # the loop first: the page waits for a free core
    except OSError:
        pass
    try:
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.server.server import Server
        from tornado.ioloop import PeriodicCallback
        feed = Feed()
        page = partial(_document, feed=feed, token=token, bench_pid=bench_pid, meshcat_url=meshcat_url)
        server = Server({"/": Application(FunctionHandler(page))}, port=port, address=HOST, num_procs=1,
                        allow_websocket_origin=[f"{HOST}:{port}", f"localhost:{port}"])
        server.start()
    except Exception as err:  # noqa: BLE001 - told to the run, which says it in one line
        print(f"error {type(err).__name__}: {err}", file=answers, flush=True)
        return 1
    inbox = queue.Queue()

    def listen():
        for line in commands:
            inbox.put(line.rstrip("\n"))
        inbox.put("close")                      # the run's end of the pipe closed: it is gone

    threading.Thread(target=listen, daemon=True).start()

    def poll():
        while not inbox.empty():
            command = inbox.get()
            if command.startswith("follow "):
                feed.follow(command[len("follow "):])
            elif command == "close":
                server.io_loop.stop()
                return
        if os.getppid() != bench_pid:
            server.io_loop.stop()
            return
        feed.read()

    PeriodicCallback(poll, READ_MS).start()
    print(f"ready {port}", file=answers, flush=True)
    server.io_loop.start()
    return 0


def _authorised(given: str, token: str) -> bool:
    return bool(given) and hmac.compare_digest(given.encode(), token.encode())


def _document(doc, feed: Feed, token: str, bench_pid: int, meshcat_url=None):
    """One open page: its own source, streamed from ``feed``; Stop enabled by the token."""
    from bokeh.layouts import column, row
    from bokeh.models import Button, ColumnDataSource, Div, PasswordInput

    from .run_figures import figures
    request = doc.session_context.request if doc.session_context else None
    given = (request.arguments.get("token", [b""])[0].decode("utf-8", "replace") if request else "")
    source = ColumnDataSource({name: np.zeros(0) for name in PLOTTED}, name="samples")
    title = Div(name="title", text="<h2 style='font-family:sans-serif;margin:4px'>ropeclean bench</h2>")
    status = Div(name="status", text="waiting for the run's log", width=700)
    notes = Div(name="notes", sizing_mode="stretch_width")
    entry = PasswordInput(title="token (printed in the console)", value=given, width=260, name="token")
    stop = Button(label="Stop (retract, disable)", button_type="danger", name="stop", width=260,
                  disabled=not _authorised(given, token))
    message = Div(name="message", width=260,
                  text="" if _authorised(given, token) else "read-only: the Stop needs the token")
    links = Div(text=f'<a href="{html.escape(meshcat_url)}" target="_blank">3-D view (Meshcat)</a>'
                if meshcat_url else "")
    plots = column(Div(text="the plots start with the run"), name="plots", sizing_mode="stretch_width")
    seen = {"cursor": 0, "settings": None}

    def on_token(attr, old, new):
        ok = _authorised(new, token)
        stop.disabled = not ok
        message.text = "" if ok else "read-only: the Stop needs the token"

    def on_stop():
        if not _authorised(entry.value, token):          # checked here, whatever the page's button showed
            message.text = "read-only: the Stop needs the token"
            return
        try:
            os.kill(bench_pid, PANEL_SIGNAL)
            message.text = "Stop sent: the unit retracts and the drives are disabled"
        except ProcessLookupError:
            message.text = "the run has already ended"
        stop.disabled = True

    def update():
        if feed.settings is not seen["settings"] and feed.settings:
            seen["settings"] = feed.settings
            s = feed.settings
            title.text = (f"<h2 style='font-family:sans-serif;margin:4px'>ropeclean bench: {html.escape(s.get('scenario', ''))}, "
                          f"{html.escape(s.get('mode', ''))}, {html.escape(str(s.get('bench', '')))}, "
                          f"{s.get('control_rate', 0):g} Hz</h2>")
            plots.children = figures(source, s)
        new, seen["cursor"] = feed.since(seen["cursor"])
        if len(new["time"]):
            source.stream(new, rollover=int(WINDOW * DISPLAY_RATE))
        if feed.tail is not None:
            status.text = status_html(feed.state())
            shown = [c for c in feed.comments if not c.startswith(("settings ", "drives ", "traceback"))][-NOTES:]
            notes.text = ("<pre style='font-size:12px;margin:0'>" + "\n".join(html.escape(c) for c in shown) + "</pre>")

    entry.on_change("value", on_token)
    stop.on_click(on_stop)
    doc.add_periodic_callback(update, UPDATE_MS)
    doc.title = "ropeclean bench panel"
    doc.add_root(column(title, row(status, column(entry, stop, message, links)), notes, plots,
                        sizing_mode="stretch_width"))
    update()


if __name__ == "__main__":       # panel.Panel.start: PORT RUN_PID [MESHCAT_URL], the token in the environment
    sys.exit(serve(int(sys.argv[1]), os.environ.get(TOKEN_VARIABLE, ""), int(sys.argv[2]),
                   sys.argv[3] if len(sys.argv) > 3 else None))
