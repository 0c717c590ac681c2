"""The emulated bench in a process of its own (``ropeclean emulate-bench``) on python-can's
``udp_multicast`` interface, so that a bench's process owns its interpreter as it would on a real
bus: a bench YAML on a private multicast group, and the emulator's process started on it."""

from __future__ import annotations

import dataclasses
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from ..config import to_dict
from ..hardware.config import REPO_DIR, BenchConfig


def udp_bench(rate: float, pipelined: bool, bench_path="hardware/bench.yaml") -> Path:
    """A bench YAML (a temporary file) on a private udp_multicast group (concurrent runs must not hear
    each other), at ``rate`` Hz."""
    bench = BenchConfig.load(bench_path)
    bench = dataclasses.replace(bench, interface="udp_multicast",
                                channel=f"239.74.{random.randint(1, 250)}.{random.randint(1, 250)}",
                                control_rate=rate, pipelined=pipelined)
    path = Path(tempfile.mkstemp(suffix=".yaml")[1])
    path.write_text(yaml.safe_dump(to_dict(bench)))
    return path


def start_emulator(config: Path, seconds: float, summary: Path | None = None) -> subprocess.Popen:
    """``ropeclean emulate-bench`` on ``config`` for ``seconds`` (its JSON summary to ``summary``),
    returned once it listens."""
    command = [sys.executable, "-m", "ropeclean_drake.cli", "emulate-bench", "--config", str(config),
               "--duration", str(seconds)] + (["--summary", str(summary)] if summary else [])
    proc = subprocess.Popen(command, cwd=REPO_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.readline()          # "emulated bench on ..." once it listens
    time.sleep(0.3)
    return proc
