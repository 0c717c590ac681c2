"""The recorded Meshcat page draws the scene in a real browser."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.realtime
def test_html_recording_runs_fast_and_prints_its_path(tmp_path):
    html = tmp_path / "rec" / "scene.html"
    proc = subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "simulate", "sim_sine_0.4hz_30mm", "--mode",
                           "ftic", "--html", str(html), "--out", str(tmp_path)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"Meshcat recording: {html.resolve()}" in proc.stdout
    simulated_in = float(proc.stdout.split("(11 s simulated in ")[1].split(" s)")[0])
    load = os.getloadavg()[0]
    if simulated_in >= 11.0 and load >= (os.cpu_count() or 1):   # measured: 11.3 s at a load of 4 on 2 cores
        pytest.skip(f"the machine is too loaded (load {load:.1f}) to tell an unpaced run from real time")
    assert simulated_in < 11.0            # not paced at real time
    assert html.stat().st_size > 100_000


@pytest.mark.skipif(BROWSER is None, reason="no Chromium on this machine (Debian: apt-get install chromium); "
                                            ".ci/run installs it")
def test_the_recorded_scene_is_drawn_in_headless_chromium(tmp_path):
    from PIL import Image
    html = tmp_path / "scene.html"
    subprocess.run([sys.executable, "-m", "ropeclean_drake.cli", "simulate", "sim_sine_0.1hz_30mm", "--mode", "ftic",
                    "--html", str(html), "--out", str(tmp_path)], cwd=REPO, check=True, capture_output=True, timeout=300)
    shot = tmp_path / "shot.png"
    subprocess.run([BROWSER, "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                    "--use-angle=swiftshader", "--window-size=900,650", "--virtual-time-budget=8000",
                    f"--screenshot={shot}", html.as_uri()], cwd=tmp_path, capture_output=True, timeout=120)
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    pads = (r > 150) & (g < 110) & (b < 110)                    # the red pads of the head
    grey = (np.abs(r - g) < 12) & (np.abs(g - b) < 12)
    assert pads.sum() > 50, "no pad drawn"
    assert (~grey).mean() > 0.005, "only the empty background"


def test_meshcat_keeps_serving_until_ctrl_c(tmp_path):
    import signal
    import time
    import urllib.request
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.5\nwall:\n  - {kind: step, amplitude: 0.005, start: 0.1}\n")
    proc = subprocess.Popen([sys.executable, "-m", "ropeclean_drake.cli", "simulate", str(scenario), "--mode", "ftic",
                             "--meshcat", "--out", str(tmp_path)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            # a background job (make test &) ignores SIGINT, and a child inherits that:
                            # give the child the default, as an interactive shell would
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        url = None
        deadline = time.time() + 120
        while time.time() < deadline:
            line = proc.stdout.readline()
            if line.startswith("serving Meshcat at "):
                url = line.split()[3].rstrip(";")
                break
            if not line and proc.poll() is not None:
                break
        assert url, proc.stderr.read()
        time.sleep(1.0)
        assert proc.poll() is None                                  # still serving after the run
        assert b"meshcat" in urllib.request.urlopen(url, timeout=10).read().lower()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "closed" in out
    finally:
        if proc.poll() is None:
            proc.kill()
