"""The bench's CAN bus: ``open_network`` on the interface of ``bench.yaml``, and the one line
(``BenchUnreachable``) for a bench that does not answer."""

from __future__ import annotations

import canopen

from .config import BenchConfig
from .epos2 import DriveError


class BenchUnreachable(DriveError):
    """The bench did not answer at bring-up: the interface cannot be opened or a node is silent."""


CHECK = ("check that the drives are powered, the CAN cable is connected and terminated (120 ohm at both "
         "ends), the node ids (bench.yaml drives.screw_nodes, brush_node) and the bitrate")


def open_network(bench: BenchConfig):
    """The canopen Network on the bench's CAN interface; ``BenchUnreachable`` when it cannot open."""
    network = canopen.Network()
    try:
        network.connect(interface=bench.interface, channel=bench.channel, bitrate=bench.bitrate)
    except Exception as err:  # noqa: BLE001 - python-can raises per-interface types
        raise BenchUnreachable(f"cannot open the CAN {bench_where(bench)}: {err}; check the interface name and "
                               "that the adapter is plugged in and up (e.g. `ip link set can0 up type can bitrate "
                               f"{bench.bitrate}`)") from err
    return network


def bench_where(bench: BenchConfig) -> str:
    return f"interface {bench.interface!r}, channel {bench.channel!r}, {bench.bitrate} bit/s"
