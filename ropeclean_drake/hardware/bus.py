"""The bus itself: the bus-load budget of the PDO map at a control rate, and the listener that counts
error frames and reads bus-off / error passive where the interface reports them."""

from __future__ import annotations

import collections
import time

import can

from ..config import ConfigError
from .config import BenchConfig
from .pdo import bus_budget, describe_budget

CAN_ERR_BUSOFF, CAN_ERR_CRTL = 0x40, 0x04       # SocketCAN error classes (linux/can/error.h)
CAN_ERR_CRTL_PASSIVE = 0x10 | 0x20              # RX / TX error passive
CAN_ERR_CNT = 0x200                             # data[6], data[7] carry the error counters


def budget_of(bench: BenchConfig) -> dict:
    d = bench.drives
    beats = 3 / (d.heartbeat_ms * 1e-3) + 1 / (d.master_heartbeat_ms * 1e-3)
    return bus_budget(bench.period, bench.bitrate, ir_every=bench.sensor_node.ir_every,
                      load_cells_on_node=bench.load_cells.source == "sensor_node", heartbeats_per_s=beats)


def check_budget(bench: BenchConfig) -> dict:
    """The bus-load budget; a rate the bus cannot carry within ``limits.max_bus_load`` is refused."""
    budget = budget_of(bench)
    if budget["load_worst"] > bench.limits.max_bus_load:
        raise ConfigError(f"bench.control_rate = {bench.control_rate:g} Hz: {describe_budget(budget)}, above "
                          f"limits.max_bus_load = {100 * bench.limits.max_bus_load:.0f} %: the bus cannot carry it")
    return budget


class BusMonitor(can.Listener):
    """Error frames within a window, and bus-off / error passive where the interface says so:
    SocketCAN error frames (class CAN_ERR_BUSOFF, CAN_ERR_CRTL), PCAN's ``status()``. canopen reports
    neither, and python-can's ``bus.state`` is a setting on most interfaces, not a measurement."""

    def __init__(self, bus, max_errors: int, window: float):
        self.bus = bus
        self.max_errors, self.window = max_errors, window
        self.errors = collections.deque()
        self.total = 0
        self.bus_off = False
        self.passive = False
        self.counters = None

    def on_message_received(self, msg):
        if not msg.is_error_frame:
            return
        now = time.monotonic()
        self.total += 1
        self.errors.append(now)
        cls = msg.arbitration_id & 0x1FFFFFFF
        if cls & CAN_ERR_BUSOFF:
            self.bus_off = True
        if cls & CAN_ERR_CRTL and len(msg.data) > 1 and msg.data[1] & CAN_ERR_CRTL_PASSIVE:
            self.passive = True
        if cls & CAN_ERR_CNT and len(msg.data) >= 8:          # the controller's TX / RX error counters
            self.counters = (msg.data[6], msg.data[7])
            self.passive = self.passive or max(self.counters) >= 128

    def _pcan_bus_off(self) -> bool:
        status = getattr(self.bus, "status", None)
        if not callable(status) or type(self.bus).__name__ != "PcanBus":
            return False
        # imported here: python-can's PCAN module warns on import where its uptime helper is missing
        from can.interfaces.pcan.basic import PCAN_ERROR_BUSOFF
        return bool(status() & PCAN_ERROR_BUSOFF)

    def faulted(self) -> bool:
        now = time.monotonic()
        while self.errors and now - self.errors[0] > self.window:
            self.errors.popleft()
        return self.bus_off or self.passive or len(self.errors) > self.max_errors or self._pcan_bus_off()
