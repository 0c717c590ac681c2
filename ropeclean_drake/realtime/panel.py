"""The bench's front panel, the run's side: ``Panel`` serves the live page (``panel_app``, a Bokeh
server) from a process of its own, so that the control loop pays nothing for it but the log it
writes anyway: the page's process follows the log file a few times a second.

Bound to 127.0.0.1 only. The page is read-only; its Stop needs the token printed in the console
(in the URL, ``?token=``, or typed on the page). A Stop sends the run ``PANEL_SIGNAL`` (SIGUSR1),
which ``runner.run_bench`` takes as it takes SIGTERM: retract, quick stop, disable, log closed,
exit code 3 (``interrupt (panel Stop)``).
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

PANEL_SIGNAL = getattr(signal, "SIGUSR1", None)
HOST = "127.0.0.1"
START_TIMEOUT = 60.0      # s for the page's process to import Bokeh and listen
TOKEN_VARIABLE = "ROPECLEAN_PANEL_TOKEN"   # the token reaches the page's process here, not on its command line


PAGE_NICENESS = 10        # the page's process yields the CPU to the control loop


def lower_priority(root_pid: int, niceness: int = PAGE_NICENESS) -> int:
    """Lower the CPU priority of the processes under ``root_pid`` (a browser showing the panel on
    the bench's own host, started from ``root_pid``), so that they never take a core from the loop;
    the number lowered. Linux (/proc); elsewhere nothing."""
    children = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            pid, rest = stat.read_text().split(" (", 1)
            children.setdefault(int(rest.rsplit(") ", 1)[1].split()[1]), []).append(int(pid))
        except (OSError, ValueError, IndexError):
            continue
    todo, lowered = list(children.get(root_pid, [])), 0
    while todo:
        pid = todo.pop()
        todo += children.get(pid, [])
        try:
            os.setpriority(os.PRIO_PROCESS, pid, max(niceness, os.getpriority(os.PRIO_PROCESS, pid)))
            lowered += 1
        except OSError:
            pass
    return lowered


class PanelError(RuntimeError):
    """The panel could not start (its port taken, Bokeh missing, no SIGUSR1 on this system)."""


def free_port() -> int:
    """A port nothing listens on at 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind((HOST, 0))
        return probe.getsockname()[1]


class Panel:
    """The live page of one run. ``start()``, then ``follow(log_path)`` once the log is open (what
    ``run_bench(on_log=...)`` calls), ``close()`` after the run. ``url`` is the read-only page,
    ``control_url`` the page with the token."""

    def __init__(self, port: int = 0, token: str | None = None, linger: float = 1.5, meshcat_url: str | None = None):
        if PANEL_SIGNAL is None:
            raise PanelError("the panel's Stop needs SIGUSR1, which this system does not have")
        self.port = port
        self.token = token or secrets.token_urlsafe(12)
        self.linger = linger
        self.meshcat_url = meshcat_url
        self.process = None

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    @property
    def control_url(self) -> str:
        return f"{self.url}?token={self.token}"

    def start(self) -> "Panel":
        """Start the page's process (``python -m ropeclean_drake.realtime.panel_app``) and wait until
        it listens."""
        import select
        if self.port == 0:
            self.port = free_port()
        else:
            with socket.socket() as probe:
                try:
                    probe.bind((HOST, self.port))
                except OSError as err:
                    raise PanelError(f"the panel's port {self.port} on {HOST} is taken ({err.strerror})") from None
        command = [sys.executable, "-m", "ropeclean_drake.realtime.panel_app", str(self.port), str(os.getpid())]
        if self.meshcat_url:
            command.append(self.meshcat_url)
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
                                        env={**os.environ, TOKEN_VARIABLE: self.token})
        ready, _, _ = select.select([self.process.stdout], [], [], START_TIMEOUT)
        line = self.process.stdout.readline().strip() if ready else ""
        if not line.startswith("ready"):
            self.close(linger=0)
            raise PanelError(f"the panel did not start: {line or f'no answer within {START_TIMEOUT:g} s'}")
        return self

    def _send(self, line: str) -> None:
        try:
            self.process.stdin.write(line + "\n")
            self.process.stdin.flush()
        except (OSError, ValueError):     # the page's process has gone: the run goes on without it
            pass

    def follow(self, log_path) -> None:
        """Show the run whose log is at ``log_path`` (just opened)."""
        self._send(f"follow {os.fspath(log_path)}")

    def close(self, linger: float | None = None) -> None:
        """Stop serving, after ``linger`` s in which open pages get the run's end."""
        if self.process is None:
            return
        linger = self.linger if linger is None else linger
        if linger > 0 and self.process.poll() is None:
            time.sleep(linger)
        self._send("close")
        try:
            self.process.wait(5.0)
        except subprocess.TimeoutExpired:
            self.process.terminate()
            self.process.wait(5.0)
        for stream in (self.process.stdin, self.process.stdout):
            try:
                stream.close()
            except OSError:
                pass
        self.process = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()
