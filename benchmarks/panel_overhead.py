"""The front panel's cost to the control loop: deadline misses with the panel open and without, in one run.

Runs ``ropeclean bench`` against an emulated bench in its own process (``udp_multicast``, as
``bench_timing.py`` does: the bench's process owns its interpreter as on a real bus; ``--in-process``:
inside the bench's process, one process less on a small host), ``--pairs``
times without the panel and with it, in alternating order (drift in the host's load falls on both).
With the panel, headless Chromium (Playwright on Debian's package) keeps the page open for the
whole run, so the page's process and the browser both run; both at a lower priority than the
loop (the page's process lowers its own; the browser as the hardware guide advises). A miss is a period more than one period
late (``SampleLog``). Prints each run, the totals and the difference in percentage points; the
target is within 0.1 pp. Runs the host stopped (exit code 7) are listed and left out of the totals.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from ropeclean_drake.emulator.process import start_emulator, udp_bench
from ropeclean_drake.realtime.logfile import read_log
from ropeclean_drake.realtime.panel import PAGE_NICENESS

REPO = Path(__file__).resolve().parent.parent
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]


def _watch(url: str, done: threading.Event, seen: dict):
    """The page open in headless Chromium until ``done``; how many samples it had at the end."""
    from playwright.sync_api import sync_playwright
    # this thread's priority, which the browser it starts inherits (Linux: per thread): below the loop's
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), PAGE_NICENESS)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=BROWSER, args=FLAGS)
        page = browser.new_page(viewport={"width": 1100, "height": 1400})
        page.goto(url)
        while not done.wait(0.5):
            pass
        seen["samples"] = page.evaluate("() => { const d = window.Bokeh && Bokeh.documents[0]; "
                                        "const s = d && d.get_model_by_name('samples'); return s ? s.data.time.length : 0; }")
        browser.close()


def run(rate: float, duration: float, panel: bool, browser: bool, in_process: bool) -> dict:
    log = Path(tempfile.mkstemp(suffix=".csv")[1])
    if in_process:
        emulator, where = None, ["--emulate", "--rate", f"{rate:g}"]
    else:
        config = udp_bench(rate, True)
        emulator, where = start_emulator(config, duration + 60), ["--config", str(config)]
    command = [sys.executable, "-m", "ropeclean_drake.cli", "bench", *where, "--quiet",
               "--duration", f"{duration:g}", "--log", str(log)] + (["--panel"] if panel else [])
    load = os.getloadavg()[0]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    done, seen, watcher = threading.Event(), {}, None
    try:
        if panel:
            url = proc.stdout.readline().split(": ", 1)[1].strip()
            proc.stdout.readline()
            if browser:
                watcher = threading.Thread(target=_watch, args=(url, done, seen), daemon=True)
                watcher.start()
        out, err = proc.communicate(timeout=duration + 300)
    finally:
        done.set()
        if watcher is not None:
            watcher.join(30)
        if emulator is not None:
            emulator.terminate()
            emulator.wait(10)
    data = read_log(log)
    late = data.get("lateness", np.zeros(0))
    return {"panel": panel, "code": proc.returncode, "samples": late.size, "misses": int(np.sum(late > 1.0 / rate)),
            "p99": 1e3 * np.percentile(late, 99) if late.size else np.nan, "load": load,
            "page_samples": seen.get("samples"), "tail": (out + err).strip().splitlines()[-1:]}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rate", type=float, default=200.0, help="control rate, Hz")
    parser.add_argument("--duration", type=float, default=20.0, help="s of bench time per run")
    parser.add_argument("--pairs", type=int, default=3, help="runs with and without the panel")
    parser.add_argument("--no-browser", action="store_true", help="the panel's process only, no page open")
    parser.add_argument("--in-process", action="store_true", help="the emulated bench inside the bench's process "
                        "(--emulate: one process less on the host, the two sharing one interpreter lock)")
    args = parser.parse_args()
    browser = BROWSER is not None and not args.no_browser
    where = "in the bench's process" if args.in_process else "in its own process"
    print(f"{args.pairs} pairs of {args.duration:g} s at {args.rate:g} Hz, emulator {where}; "
          f"with the panel: {'the page open in headless Chromium' if browser else 'no page open'}")
    print(f"{'panel':>6s} {'exit':>5s} {'samples':>8s} {'misses':>7s} {'miss %':>7s} {'p99 late':>9s} {'load':>5s}")
    runs = []
    for k in range(args.pairs):
        for panel in ((False, True) if k % 2 == 0 else (True, False)):
            r = run(args.rate, args.duration, panel, browser, args.in_process)
            runs.append(r)
            print(f"{'yes' if panel else 'no':>6s} {r['code']:5d} {r['samples']:8d} {r['misses']:7d} "
                  f"{100 * r['misses'] / max(1, r['samples']):7.2f} {r['p99']:7.2f}ms {r['load']:5.2f}"
                  + (f"  page had {r['page_samples']} samples" if r["page_samples"] is not None else "")
                  + ("" if r["code"] in (0, 5) else f"  {r['tail']}"), flush=True)
    share = {}
    for panel in (False, True):
        kept = [r for r in runs if r["panel"] == panel and r["code"] != 7]
        samples = sum(r["samples"] for r in kept)
        share[panel] = 100 * sum(r["misses"] for r in kept) / max(1, samples)
        print(f"{'with' if panel else 'without'} the panel: {share[panel]:.3f} % missed of {samples} samples "
              f"({len(kept)} runs, {sum(r['code'] == 7 for r in runs if r['panel'] == panel)} stopped by the host)")
    if not all(any(r["panel"] == panel and r["code"] != 7 for r in runs) for panel in (False, True)):
        print("no verdict: the host stopped every run of one kind (exit code 7); try a lower --rate or a quieter host")
        return
    diff = share[True] - share[False]
    print(f"difference: {diff:+.3f} percentage points ({'within' if abs(diff) <= 0.1 else 'NOT within'} 0.1 pp)")


if __name__ == "__main__":
    main()
