"""The hardware station on an emulated bench: the same ``hardware.station`` Diagram, handed the bus of
an ``EmulatedBench`` (lock-step or real time, its wall moved by ``hardware.emulated_wall``)."""

from __future__ import annotations

from ..hardware.config import BenchConfig
from ..hardware.station import build_hardware_station
from ..physics.disturbances import Disturbance
from .bench import EmulatedBench


def make(config, meshcat=None):
    """The station registry's entry point for ``kind: hardware`` with ``hardware.emulate: true``."""
    if meshcat is not None:
        raise ValueError("Meshcat shows the multibody station's geometry; the hardware station has none")
    hw = config.hardware
    bench = BenchConfig.load(hw.bench or "hardware/bench.yaml")
    emulator = EmulatedBench(bench, config, Disturbance.from_data(hw.emulated_wall or []), clock=hw.emulated_clock)
    return build_hardware_station(config, bench, network=emulator.connect_master(), peer=emulator)
