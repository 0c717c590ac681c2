"""Master loss as it happens: the bench's process is killed (SIGKILL) mid-run, and the emulated
drives, in their own process on python-can's udp_multicast interface, must quick-stop by
themselves within their consumer heartbeat time plus one cycle of the master's last frame.

Prints, per trial and drive, the time from the master's last frame to the drive's quick stop.
"""

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ropeclean_drake.hardware.config import BenchConfig

from ropeclean_drake.emulator.process import start_emulator, udp_bench
from ropeclean_drake.hardware.config import REPO_DIR as REPO


def trial(kill_after: float) -> dict:
    config = udp_bench(500.0, True)
    summary = Path(tempfile.mkstemp(suffix=".json")[1])
    log = Path(tempfile.mkstemp(suffix=".csv")[1])
    emulator = start_emulator(config, 60.0, summary)
    bench = subprocess.Popen([sys.executable, "-m", "ropeclean_drake.cli", "bench", "--config", str(config),
                              "--duration", "30", "--log", str(log)], cwd=REPO,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        rows = 0
        while time.time() < deadline and bench.poll() is None:
            rows = sum(1 for line in log.read_text().splitlines() if line and not line.startswith("#"))
            if rows * BenchConfig.load(str(config)).period > kill_after:
                break
            time.sleep(0.05)
        if bench.poll() is not None:
            raise RuntimeError(f"the bench ended before the kill: {bench.stderr.read()}")
        bench.send_signal(signal.SIGKILL)
        bench.wait(10)
        time.sleep(0.5)
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(20)
    out = json.loads(summary.read_text())
    bench_config = BenchConfig.load(str(config))
    limit = bench_config.drives.consumer_heartbeat_ms * 1e-3 + bench_config.period
    reactions = {n: (d["quick_stop_at"] - out["last_master_frame"]) if d["quick_stop_at"] is not None else None
                 for n, d in out["drives"].items()}
    return {"rows": rows, "reactions": reactions, "limit": limit, "states": {n: d["state"] for n, d in out["drives"].items()},
            "passed": all(r is not None and r <= limit + 1e-6 for r in reactions.values())}


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--kill-after", type=float, default=1.0, help="s of bench time before the kill")
    args = parser.parse_args()
    passed = 0
    for k in range(args.trials):
        r = trial(args.kill_after)
        passed += r["passed"]
        shown = ", ".join(f"node {n} {1e3 * v:.1f} ms" if v is not None else f"node {n} never"
                          for n, v in r["reactions"].items())
        print(f"trial {k + 1}: killed after {r['rows']} samples; quick stop after the master's last frame: {shown} "
              f"(limit {1e3 * r['limit']:.0f} ms); states {r['states']}", flush=True)
    print(f"{passed}/{args.trials} trials: every drive quick-stopped by itself in time")


if __name__ == "__main__":
    main()
