"""The front panel and the run report: the log read as it grows equals the log read whole; the
panel's thinning keeps every miss; the report is one self-contained page; and in headless
Chromium (Playwright driving Debian's package) the report draws its plots without a network
request, and the live panel of an emulated bench updates, ignores a Stop without the token and
stops the run in order with it."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ropeclean_drake.realtime.logfile import LogTail, log_comments, log_settings, read_log
from ropeclean_drake.realtime.panel import lower_priority
from ropeclean_drake.realtime.panel_app import DISPLAY_RATE, Feed
from ropeclean_drake.realtime.run_figures import PAD_COLORS, log_metrics, plot_columns, thin
from ropeclean_drake.realtime.run_report import SAMPLE_LOG, report_html, write_report

REPO = Path(__file__).resolve().parents[1]
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run"]


def test_the_log_read_as_it_grows_equals_the_log_read_whole(tmp_path):
    text = SAMPLE_LOG.read_text()
    grown = tmp_path / "log.csv"
    tail, pieces, comments = LogTail(grown), [], []
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.integers(0, len(text), 40))        # cut anywhere, mid-line included
    with grown.open("w") as handle:
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(text)]):
            handle.write(text[a:b])
            handle.flush()
            rows, notes = tail.read()
            pieces.append(rows)
            comments += notes
    whole = read_log(SAMPLE_LOG)
    for name, values in whole.items():
        got = [v for rows in pieces for v in rows.get(name, [])]
        if values.dtype.kind == "f":
            np.testing.assert_array_equal(np.asarray(got, float), values)
        else:
            assert got == list(values)
    assert comments == log_comments(SAMPLE_LOG)
    assert log_settings(comments)["control_rate"] == 100.0


def test_the_panel_thins_the_plots_but_counts_every_miss(tmp_path):
    rate, n = 500.0, 2003
    rng = np.random.default_rng(1)
    lateness = rng.normal(-1e-4, 2e-4, n)
    lateness[[7, 500, 1999]] = [0.0035, 0.0021, 0.009]               # three misses (> 2 ms)
    log = tmp_path / "log.csv"
    with log.open("w") as handle:
        handle.write("time,lateness,force_1,force_2\n")
        handle.write(f'# settings {{"control_rate": {rate}, "realtime": true}}\n')
        for k in range(n):
            handle.write(f"{k / rate:.6f},{lateness[k]:.6f},{30 + np.sin(k / 50):.5f},30\n")
    feed = Feed()
    feed.follow(log)
    feed.read()
    assert feed.samples == n and feed.misses == 3
    k = int(round(rate / DISPLAY_RATE))
    assert len(feed.columns["time"]) == len(range(0, n, k))
    np.testing.assert_allclose(feed.columns["time"], np.arange(0, n, k) / rate, atol=1e-6)
    worst = feed.columns["lateness_ms"]
    assert np.sum(worst > 2.0) == 3 and worst.max() == pytest.approx(9.0)   # the thinned plot shows each miss
    cols = plot_columns(read_log(log))
    thinned = thin(cols, 100)
    assert len(thinned["time"]) <= 100 and np.nanmax(thinned["lateness_ms"]) == pytest.approx(9.0)


def test_the_report_is_one_page_with_the_logs_metrics(tmp_path):
    page = write_report(SAMPLE_LOG, tmp_path)
    text = page.read_text()
    assert page.name == "sample_bench_log.html"
    assert "<script src=" not in text and "<link " not in text        # every script and style inline
    data = read_log(SAMPLE_LOG)
    keep = data["time"] >= 1.0
    both = np.column_stack([data["force_1"], data["force_2"]])[keep]
    metrics = log_metrics(plot_columns(data), 0.01)
    assert metrics["force STD from 1 s (N)"] == pytest.approx(np.nanstd(both))
    assert metrics["deadline misses"] == int(np.sum(data["lateness"] > 0.01))
    assert f"{metrics['force STD from 1 s (N)']:.4g}" in text
    assert "stopped by" in text and "exit code 0 (end)" in text
    assert "switch on disabled" in text                          # the drives' last logged state
    assert "Lateness of each period" in text
    lockstep = tmp_path / "lockstep.csv"            # a run not paced (--fast): its lateness means nothing
    lockstep.write_text(SAMPLE_LOG.read_text().replace('"realtime": true', '"realtime": false'))
    assert "Lateness of each period" not in report_html(lockstep) and "deadline misses" not in report_html(lockstep)
    with pytest.raises(ValueError, match="neither a bench log"):
        bad = tmp_path / "bad.csv"
        bad.write_text("a,b\n1,2\n")
        report_html(bad)


def test_the_report_command_needs_a_log_or_the_sample(tmp_path):
    from ropeclean_drake.cli import main
    assert main(["report", "--out", str(tmp_path)]) == 2
    assert main(["report", "--sample", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "sample_bench_log.html").exists()


@pytest.fixture(scope="module")
def chromium():
    if BROWSER is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium); .ci/run installs it")
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=BROWSER, args=CHROMIUM_FLAGS)
        lower_priority(os.getpid())      # the browser below the bench, as on a bench's own host (its docs)
        yield browser
        browser.close()


SAMPLES = "() => { const d = window.Bokeh && Bokeh.documents[0]; const s = d && d.get_model_by_name('samples'); " \
          "const n = s ? s.data.time.length : 0; return n ? [n, s.data.time[n - 1], s.data.force_1[n - 1]] : null; }"


def model(name: str, expression: str) -> str:
    """A page function: ``expression`` of the Bokeh model ``name`` (``m``), null before it exists."""
    return (f"() => {{ const d = window.Bokeh && Bokeh.documents[0]; const m = d && d.get_model_by_name('{name}'); "
            f"return m ? {expression} : null; }}")


def test_the_report_of_the_packaged_sample_draws_its_plots_offline(tmp_path, chromium):
    from PIL import Image
    page_file = write_report(SAMPLE_LOG, tmp_path)
    page = chromium.new_page(viewport={"width": 1100, "height": 1700})
    requests = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(page_file.as_uri())
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=30_000)
    page.wait_for_timeout(1500)
    shot = tmp_path / "report.png"
    page.screenshot(path=str(shot), full_page=True)
    page.close()
    assert requests == [page_file.as_uri()]                     # the page itself, nothing from the network
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    for color in PAD_COLORS:                                     # both pads' force lines are drawn
        rgb = [int(color[i:i + 2], 16) for i in (1, 3, 5)]
        assert (np.abs(image - rgb).sum(axis=2) < 40).sum() > 300, color


def _bench_process():
    """In the bench's process before it starts: SIGINT as an interactive shell gives it (a background
    ``make test &`` ignores it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_bench(tmp_path, duration=60.0, rate=100.0):
    log = tmp_path / "bench_log.csv"
    proc = subprocess.Popen([sys.executable, "-m", "ropeclean_drake.cli", "bench", "--emulate", "--panel", "--quiet",
                             "--rate", f"{rate:g}", "--duration", f"{duration:g}", "--log", str(log)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_bench_process)
    urls = {}
    deadline = time.time() + 120
    while time.time() < deadline and len(urls) < 2:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
        if line.startswith("front panel (read-only): "):
            urls["read_only"] = line.split(": ", 1)[1].strip()
        elif line.startswith("front panel with the Stop: "):
            urls["control"] = line.split(": ", 1)[1].split()[0]
    return proc, log, urls


def _skip_if_slow(proc, out=None):
    """Skip when the run stopped because this host could not hold its rate (exit code 7), or the
    supervisor took over for stale samples (a host stall): the panel is not what is judged then."""
    log = Path(proc.args[proc.args.index("--log") + 1])
    stopped_slow = log.exists() and any(c.startswith("exit_code: 7") for c in log_comments(log))
    if proc.poll() is None and not stopped_slow:
        return
    if proc.poll() is None:
        proc.wait(30)
    if out is None:
        out = proc.stdout.read()
    if proc.returncode == 7 or (proc.returncode == 5 and "stale" in out):
        pytest.skip(f"the host could not hold the bench's rate (load {os.getloadavg()[0]:.1f}): {out.strip()[-300:]} "
                    f"{proc.stderr.read().strip()[-400:]}")


@pytest.mark.realtime
def test_the_live_panel_updates_and_only_its_token_stops_the_run(tmp_path, chromium):
    proc, log, urls = _start_bench(tmp_path)
    try:
        assert set(urls) == {"read_only", "control"}, proc.stderr.read() if proc.poll() is not None else urls
        assert urls["read_only"].startswith("http://127.0.0.1:") and "token=" in urls["control"]
        page = chromium.new_page(viewport={"width": 1100, "height": 1400})
        page.goto(urls["read_only"])
        try:
            page.wait_for_function(SAMPLES.replace("return n ?", "return n > 20 ?"), timeout=90_000)
        except Exception:
            _skip_if_slow(proc)
            raise
        first = page.evaluate(SAMPLES)
        page.wait_for_timeout(1500)
        second = page.evaluate(SAMPLES)
        _skip_if_slow(proc)
        assert second[0] > first[0] and second[1] > first[1] + 0.5    # new samples, a second of bench time later
        # read-only: the Stop is disabled; enabled behind the server's back and clicked, it does nothing
        assert page.evaluate(model("stop", "m.disabled")) is True
        page.evaluate(model("stop", "(m.disabled = false)"))
        page.get_by_role("button", name="Stop").click(timeout=10_000)
        page.wait_for_timeout(2000)
        assert "needs the token" in page.evaluate(model("message", "m.text"))
        _skip_if_slow(proc)
        assert proc.poll() is None, "a Stop without the token stopped the run"
        assert not any(line.startswith("stopped_by") for line in log_comments(log)), log_comments(log)[-6:]
        page.close()
        # with the token: the orderly stop, its exit code and an intact log
        page = chromium.new_page()
        try:
            page.goto(urls["control"])
            page.wait_for_function(model("stop", "m.disabled === false"), timeout=30_000)
            page.get_by_role("button", name="Stop").click(timeout=10_000)
        except Exception:
            _skip_if_slow(proc)          # the host stopped the run (and with it the panel) first
            raise
        out, _ = proc.communicate(timeout=60)
        page.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    _skip_if_slow(proc, out)
    assert proc.returncode == 3, out
    assert "stopped by: interrupt (panel Stop)" in out
    comments = log_comments(log)
    assert "stopped_by: interrupt (panel Stop)" in comments and "exit_code: 3 (interrupt)" in comments
    assert any(c.startswith("stop: retracted to x1_min") for c in comments)
    drives = [c for c in comments if c.startswith("drives ")]
    assert "switch on disabled" in drives[-1] and "operation enabled" not in drives[-1]
    data = read_log(log)
    steps = np.diff(data["time"])
    assert data["time"].size > 100 and np.allclose(steps, 0.01, atol=1e-6)    # every period, none torn
    assert f"{data['time'].size} samples" in out


def test_a_simulation_with_the_panel_logs_what_it_simulates(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 2.0\nwall:\n  - {kind: sine, amplitude: 0.01, frequency: 0.5, start: 0.5}\n")
    series = tmp_path / "series.csv"
    proc = subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "simulate", str(scenario), "--plant", "linear",
                           "--mode", "ftic+dob", "--panel", "--pace", "4", "--out", str(tmp_path), "--csv", str(series)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "front panel with the Stop: http://127.0.0.1:" in proc.stdout
    log = tmp_path / "short_ftic+dob_linear_log.csv"
    data, simulated = read_log(log), read_log(series)
    settings = log_settings(log)
    assert settings["bench"] == "simulated linear" and settings["pace"] == 4.0
    n = min(data["time"].size, simulated["time_s"].size)
    assert n >= 0.99 * simulated["time_s"].size
    for side in (1, 2):            # the live log holds the very samples of the run
        ours = np.interp(simulated["time_s"][10:n - 10], data["time"], data[f"force_{side}"])
        np.testing.assert_allclose(ours, simulated[f"force_measured_{side}_N"][10:n - 10], rtol=6e-7)   # %.7g
    assert "exit_code: 0 (end)" in log_comments(log)


def test_the_panels_stop_ends_a_paced_simulation_with_the_interrupt_code(tmp_path):
    from ropeclean_drake.realtime.panel import PANEL_SIGNAL
    scenario = tmp_path / "long.yaml"
    scenario.write_text("duration: 60.0\nwall:\n  - {kind: sine, amplitude: 0.01, frequency: 0.5}\n")
    proc = subprocess.Popen([sys.executable, "-m", "ropeclean_drake.cli", "simulate", str(scenario), "--plant",
                             "linear", "--mode", "ftic", "--panel", "--out", str(tmp_path)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "long_ftic_linear_log.csv"
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (log.exists() and read_log(log).get("time", np.zeros(0)).size > 500):
            time.sleep(0.2)
        proc.send_signal(PANEL_SIGNAL)          # what the panel's Stop sends
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err
    assert "stopped by: interrupt (panel Stop)" in out
    comments = log_comments(log)
    assert "stopped_by: interrupt (panel Stop)" in comments and "exit_code: 3 (interrupt)" in comments
    t = read_log(log)["time"]
    assert 0.5 < t[-1] < 30 and np.allclose(np.diff(t), np.diff(t)[0])
