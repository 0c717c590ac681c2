"""The hardware guide's two pictures: docs/panel.png (the live front panel of an emulated bench run,
a few seconds in) and docs/report.png (the report of the packaged sample log), in headless Chromium.

    .venv/bin/python scripts/docs_screenshots.py
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from playwright.sync_api import sync_playwright

from ropeclean_drake.realtime.panel import lower_priority
from ropeclean_drake.realtime.run_report import SAMPLE_LOG, write_report

REPO = Path(__file__).resolve().parents[1]
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
ATTEMPTS = 5
DRAWN = ("() => { const d = window.Bokeh && Bokeh.documents[0]; const s = d && d.get_model_by_name('samples'); "
         "return s && s.data.time.length > 200; }")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]


def main():
    out = Path(tempfile.mkdtemp())
    page_file = write_report(SAMPLE_LOG, out)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=BROWSER, args=FLAGS)
        lower_priority(os.getpid())          # the browser below the bench, started after it
        page = browser.new_page(viewport={"width": 1100, "height": 1250})
        page.goto(page_file.as_uri())
        page.wait_for_timeout(2000)
        page.screenshot(path=str(REPO / "docs" / "report.png"))
        for _ in range(ATTEMPTS):              # a run the host stopped (exit code 7) is no picture of the panel
            bench = subprocess.Popen([sys.executable, "-m", "ropeclean_drake.cli", "bench", "--emulate", "--panel",
                                      "--quiet", "--rate", "100", "--duration", "30", "--scenario",
                                      "sim_sine_0.4hz_30mm", "--log", str(out / "bench_log.csv")],
                                     cwd=REPO, stdout=subprocess.PIPE, text=True)
            bench.stdout.readline()
            control = bench.stdout.readline().split(": ", 1)[1].split()[0]
            page = browser.new_page(viewport={"width": 1100, "height": 1250})
            page.goto(control)
            try:                               # bring-up, then about eight seconds of the run drawn
                page.wait_for_function(DRAWN, timeout=60_000)
                page.wait_for_timeout(1000)
            except Exception:  # noqa: BLE001 - the run ended first: tried again below
                pass
            running = bench.poll() is None
            if running:
                page.screenshot(path=str(REPO / "docs" / "panel.png"))
            page.close()
            bench.terminate()
            bench.wait(60)
            if running:
                print("docs/panel.png, docs/report.png")
                break
            print(f"the run stopped before the picture (exit code {bench.returncode}); again")
        browser.close()


if __name__ == "__main__":
    main()
