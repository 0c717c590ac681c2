"""An adversarial emulated bench on a python-can bus: three software EPOS2 nodes
(``drive``) and a sensor node backed by the simulated plant (``plant``), so that
the hardware station runs over CAN with no hardware (tests, ``ropeclean bench --emulate``,
``ropeclean emulate-bench``) and fails where a real drive would: the drives are built
from an EDS with the maker's defaults and act on what was written into their dictionaries.

``clock="sync"`` (lock-step) advances one period per SYNC, for fast tests; ``clock="wall"`` runs on
the drives' own real-time clock with the bus modelled: every frame takes its bits at the bitrate,
in arbitration order, and the drives answer SYNC after a latency. Faults can be injected
(``inject``): see ``Faults``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import struct
import threading
import time
import uuid

import can
import canopen
import cantools
import numpy as np

from ..hardware import ds402
from ..hardware.pdo import POSITION_MODE, frame_bits
from ..hardware.scaling import ScrewEncoder
from ..model.units import rpm_to_rad_s
from ..physics import kinematics
from ..physics.brush import BrushConfig
from ..physics.disturbances import Disturbance
from ..physics.kinematics import nut_travel
from ..station.config import StationConfig
from .adapter import MailboxAdapter
from .drive import EmulatedDrive
from .faults import Faults
from .plant import UnilateralPlant
from .sensor_node import send_sensor_node

log = logging.getLogger(__name__)
CAN_ERR_BUSOFF = 0x40          # SocketCAN error class bits (linux/can/error.h)
CAN_ERR_CRTL = 0x04
DRIVE_LATENCY = 100e-6         # s from the end of SYNC to a drive's first TPDO on the bus

# s, how long a notifier's read waits for a frame before it looks whether it is stopped: canopen's
# 1 s makes every disconnect of an emulated bus wait up to 1 s for its reader thread
NOTIFIER_CYCLE = 0.05


class EmulatedBench:
    """The bench: drives, sensor node and plant on a private virtual CAN channel.

    Parameters
    ----------
    bench : BenchConfig
    station_config : StationConfig of the simulated plant behind the bench (the linear station's model).
    disturbance : wall motion over bench time.
    clock : "sync" (one period per SYNC, lock-step) or "wall" (its own real-time clock, bus modelled).
    object_dictionary : EDS the drives are built from (default: the bench's).
    """

    def __init__(self, bench, station_config=None, disturbance: Disturbance | None = None,
                 load_cell_bias_mv=None, seed: int = 0, clock: str = "sync", object_dictionary=None,
                 interface: str = "virtual", channel: str | None = None, auto_wall: bool = False,
                 serials: dict | None = None, start_enabled=(), adapter_mailboxes: int = 1, switch_input: int = 4):
        """``serials``: 0x1018/4 per node (default 0x0A120000 + node id); ``start_enabled``: nodes
        found in OPERATION ENABLED (left so by another master); ``adapter_mailboxes``: > 1 gives the
        master's adapter that many transmit mailboxes, which send frames queued together by priority
        (SYNC first); ``switch_input``: the digital input the home switches are wired to."""
        if clock not in ("sync", "wall"):
            raise ValueError(f"clock must be 'sync' or 'wall', got {clock!r}")
        self.bench, self.clock = bench, clock
        self.period = bench.period
        self.interface = interface
        self.channel = channel or f"{bench.channel}-{uuid.uuid4().hex[:8]}"
        self.auto_wall = auto_wall      # its own process: the wall starts once both screws are referenced
        self.config = station_config or StationConfig(kind="linear")
        self.config = dataclasses.replace(self.config, kind="linear", time_step=bench.period,
                                          control_period=bench.period)
        self.geom = self.config.load_geometry()
        x1, x2 = self.config.initial_pose
        self.h0 = np.array(kinematics.ends_from_pose(self.geom, x1, x2))
        self.q0 = np.array(kinematics.inverse(self.geom, x1, x2))
        self.plant = UnilateralPlant(self.config, self.geom, self.h0, bench.period)
        self.pose_and_wall = np.r_[x1, x2, self.plant.faces(np.zeros(2))]
        self.q, self.qdot = self.q0.copy(), np.zeros(2)
        lo, hi = nut_travel(self.geom, margin=0.005)
        self.stops = [(lo[i], hi[i]) for i in range(2)]          # the ends of the screws
        self.home_switch = kinematics.inverse(self.geom, self.geom.x1_min, 0.0)   # at the retracted pose
        self._lo, self._hi = np.array([s[0] for s in self.stops]), np.array([s[1] for s in self.stops])
        self._jinv = np.linalg.inv(kinematics.ends_jacobian_q(self.geom, *self.q0, pose=self.config.initial_pose))
        self._h = self.h0.copy()
        self.disturbance = disturbance or Disturbance()
        self.brush = BrushConfig(preset=self.config.brush.preset, amplitude=self.config.brush.amplitude)
        self.brush_angle = 0.0
        d = bench.drives
        self.encoder = ScrewEncoder(d.encoder_pulses, d.gear_ratio, d.lead)
        self.bias = np.asarray(bench.load_cells.offset_mv if load_cell_bias_mv is None else load_cell_bias_mv, float)
        self.rng = np.random.default_rng(seed)
        self.faults = Faults()
        self.ir_mounts = self.config.ir.mounts
        self.now = 0.0                  # the drives' clock, s
        self.wall_t0 = None             # drives' time at which the wall starts to move (``start_wall``)
        self.sync_count = 0
        self.force = np.full(2, self.config.initial_force)
        self.analog = np.round(self.force / np.asarray(bench.load_cells.gain) + self.bias)
        self.history = []
        self.after_write = []
        self._delayed = []
        self._lock = threading.RLock()
        self.sent = set()               # lock-step: which COB-IDs went out for the last SYNC
        self.cycle_done = threading.Event()
        self.last_master_frame = None   # drive-clock time of the master's last frame on the bus
        self.bus_free_at = 0.0
        self.bus_bits = 0
        self._burst = []
        self._closed = False
        self.errors = 0                 # exceptions inside the emulator (a test asserts none)
        self.serials = dict(serials or {})
        self.switch_input = switch_input
        self.adapter_mailboxes = adapter_mailboxes
        self.end_stop_hit = [False, False]   # a nut was driven into its end stop
        self.q_max = self.q0.copy()        # the furthest each nut went toward the switch side
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = NOTIFIER_CYCLE
        self.network.connect(interface=interface, channel=self.channel, receive_own_messages=False)
        od = object_dictionary or bench.resolve(d.object_dictionary)
        self.drives = {n: EmulatedDrive(self, n, od, "screw") for n in d.screw_nodes}
        self.drives[d.brush_node] = EmulatedDrive(self, d.brush_node, od, "brush")
        for n, drive in self.drives.items():              # an incremental encoder reads 0 at power-up
            i = self.screw_index(drive)
            drive.offset_counts = -self.encoder.to_counts(self.q[i]) if i is not None else 0
            drive.put(0x1018, 4, self.serial(n))
            if n in start_enabled:
                drive.state, drive.previous_controlword = ds402.State.OPERATION_ENABLED, ds402.ENABLE_OPERATION
        self.dbc = cantools.database.load_file(str(bench.resolve(bench.sensor_node.dbc)))
        # what a master sends: NMT, SYNC, SDO requests, RPDOs to our drives, its heartbeat
        self._master_cobs = {0x000, 0x080, 0x700 + d.master_node_id} | {
            base + n for n in self.drives for base in (0x200, 0x300, 0x400, 0x500, 0x600)}
        self.network.notifier.add_listener(self)        # every frame: RPDOs by mapping, SYNC, heartbeats
        self._can = can
        self._sdo_handlers = {n: drive.local.sdo.on_request for n, drive in self.drives.items()}
        self._start = time.perf_counter()
        if clock == "wall":
            self._threads = [threading.Thread(target=self._run_clock, daemon=True, name="emulated-drives")]
            for thread in self._threads:
                thread.start()

    def serial(self, node_id: int) -> int:
        return self.serials.get(node_id, 0x0A120000 + node_id)

    def screw_index(self, drive):
        nodes = self.bench.drives.screw_nodes
        return nodes.index(drive.node_id) if drive.node_id in nodes else None

    # --- the master connects here ----------------------------------------------------------------
    def connect_master(self):
        """A canopen Network for the master side, on the bench's channel."""
        network = canopen.Network()
        network.NOTIFIER_CYCLE = NOTIFIER_CYCLE
        network.connect(interface=self.interface, channel=self.channel, receive_own_messages=False)
        if self.adapter_mailboxes > 1:
            network.bus.send = MailboxAdapter(network.bus.send)
        return network

    def inject(self, **changes):
        """Set fault fields (see ``Faults``); ``emcy_node`` and ``quick_stop_node`` act at once."""
        with self._lock:
            for key, value in changes.items():
                if not hasattr(self.faults, key):
                    raise ValueError(f"unknown fault {key!r}")
                setattr(self.faults, key, value)
            if changes.get("emcy_node") is not None:
                self.drives[changes["emcy_node"]].fault(self.faults.emcy_code)
            if changes.get("quick_stop_node") is not None:
                self.drives[changes["quick_stop_node"]].quick_stop()
            if changes.get("reboot_node") is not None:
                self.drives[changes["reboot_node"]].reboot()
            for n, drive in self.drives.items():   # a silent drive: nobody serves its SDO requests
                self.network.unsubscribe(0x600 + n)
                if not self.faults.sdo_silent:
                    self.network.subscribe(0x600 + n, self._sdo_handlers[n])
            for _ in range(int(changes.get("error_frames", 0))):
                self._error_frame(0x20000004, bytes([0, 0x08, 0, 0, 0, 0, 96, 0]))   # controller: warning
            if changes.get("bus_off"):
                self._error_frame(0x20000000 | CAN_ERR_BUSOFF, bytes(8))

    def _error_frame(self, can_id, data):
        self.network.bus.send(self._can.Message(is_error_frame=True, arbitration_id=can_id, data=data,
                                                is_extended_id=True))

    # --- the bus ------------------------------------------------------------------------------------
    def __call__(self, msg):                  # python-can's Notifier calls its listeners
        try:
            self.on_message_received(msg)
        except Exception:  # noqa: BLE001 - an emulator bug must not stop the bus's notifier
            log.exception("emulated bench: frame 0x%X", msg.arbitration_id)
            self.errors += 1

    def on_message_received(self, msg):      # can.Listener: every frame of the master
        if msg.is_error_frame or self._closed:
            return
        cob, data = msg.arbitration_id, bytes(msg.data)
        if cob not in self._master_cobs:       # our own frames, looped back by some interfaces
            return
        with self._lock:
            self._occupy(len(data))
            self.last_master_frame = self.now
            if cob == 0x80:
                self._on_sync()
        if cob == 0x80:
            self._send_burst()
            return
        with self._lock:
            if 0x701 <= cob <= 0x77F:
                for drive in self.drives.values():
                    consumer = drive.get(0x1016, 1)
                    if (consumer >> 16) & 0x7F == cob - 0x700:
                        drive.master_seen = self.now
                return
            if 0x601 <= cob <= 0x67F and cob - 0x600 in self.drives:   # an SDO request: canopen has stored it
                self.drives[cob - 0x600]._memo.clear()
            for drive in self.drives.values():
                drive.on_frame(cob, data)
            self._run_after_write()

    def on_error(self, exc):
        pass

    def stop(self):  # can.Listener interface
        pass

    def _run_after_write(self):
        while self.after_write:
            self.after_write.pop(0)()

    def _occupy(self, data_bytes):
        """A frame takes the bus for its bits (wall clock); returns when it has been sent."""
        bits = frame_bits(data_bytes)
        self.bus_bits += bits
        if self.clock != "wall":
            return self.now
        start = max(time.perf_counter(), self.bus_free_at)
        self.bus_free_at = start + bits / self.bench.bitrate
        return self.bus_free_at

    def send(self, cob, payload, at: float | None = None):
        """Send a frame: now (lock-step, or an event such as a heartbeat or EMCY), or in the answer
        to a SYNC (``at`` given, wall clock), which goes out when the modelled bus has carried it."""
        if self.faults.bus_off:
            return
        if self.clock == "wall" and at is not None:
            self._burst.append((at, cob, payload))
            return
        if self.clock == "wall":
            self._occupy(len(payload))
        self.sent.add(cob)
        self.network.send_message(cob, payload)

    def _send_burst(self):
        """Wall clock: the answer to a SYNC, frame after frame as the bus carries them (called by the
        bus's receive thread, outside the lock: a real bus is serial too)."""
        burst, self._burst = self._burst, []
        for at, cob, payload in burst:
            bits = frame_bits(len(payload))
            with self._lock:
                self.bus_bits += bits
                end = self.bus_free_at = max(at, self.bus_free_at) + bits / self.bench.bitrate
            wait = end - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            if not self.faults.bus_off:
                self.network.send_message(cob, payload)

    def emcy(self, drive, code):
        self.send(0x80 + drive.node_id, struct.pack("<HB5s", code, 0x01, b"\0" * 5))

    def _run_clock(self):
        next_tick = time.perf_counter()
        while not self._closed:
            next_tick += self.period
            with self._lock:
                self._tick()
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_tick = time.perf_counter()

    # --- one period of the drives and the plant ------------------------------------------------------
    def _tick(self):
        T = self.period
        self.now += T
        for drive in self.drives.values():
            drive.tick(T)
            for cob, payload in drive.tpdos(sync=False):
                self.send(cob, payload)
        self._step_plant()

    def _on_sync(self):
        self.sync_count += 1
        if self.auto_wall and self.wall_t0 is None and all(
                self.drives[n].referenced and self.drives[n].mode == POSITION_MODE for n in self.bench.drives.screw_nodes):
            self.wall_t0 = self.now + 1.5     # after the move to the start pose and the settling
        self.sent = set()
        for drive in self.drives.values():
            drive.take_over()
        if self.clock == "sync":
            self._tick()
            self._send_cycle(self.now)
            self.cycle_done.set()
        else:
            self._send_cycle(max(self.bus_free_at, time.perf_counter()) + DRIVE_LATENCY + self.faults.tpdo_late)

    def _step_plant(self):
        d = self.bench.drives
        q_cmd = np.array([self.drives[n].demand if self.drives[n].demand is not None else self.q[i]
                          for i, n in enumerate(d.screw_nodes)])
        if self.faults.obstruction:
            q_cmd = self.q.copy()
        for i in range(2):
            if not self._lo[i] <= q_cmd[i] <= self._hi[i]:
                self.end_stop_hit[i] = True
        q_cmd = np.clip(q_cmd, self._lo, self._hi)
        brush = self.drives[d.brush_node]
        self.brush_angle += rpm_to_rad_s(brush.velocity / d.brush_gear_ratio) * self.period
        e = self.brush.amplitudes * math.sin(self.brush_angle)
        try:
            self._h = np.array(kinematics.ends_from_nuts(self.geom, *q_cmd))
        except ValueError:       # no assembled pose: the links stay where they last were (a hard stop)
            self.end_stop_hit = [True, True]
        t = 0.0 if self.wall_t0 is None else self.now - self.wall_t0
        wall = np.asarray(self.disturbance.evaluate([t])[0], float)
        h, hdot, force, w = self.plant.step(self._h - self.h0, wall, e)
        try:
            q = np.array(kinematics.nuts_from_ends(self.geom, *h, check=False))
            pose = kinematics.pose_from_ends(self.geom, *h)
        except ValueError:
            q, pose = self.q, self.pose_and_wall[:2]
        self.q = np.clip(q, self._lo, self._hi)
        self.q_max = np.maximum(self.q_max, self.q)
        self.qdot = self._jinv @ hdot
        self.force = force
        self.pose_and_wall = np.r_[pose, self.plant.faces(w)]
        lc = self.bench.load_cells
        if not self.faults.stuck_force:
            self._raw = np.round(self.force / np.asarray(lc.gain) + self.bias + self.rng.normal(0, 0.6, 2))
        lo, hi = lc.analog_range_mv
        self.analog = np.full(2, hi) if self.faults.force_out_of_range else \
            np.clip(self._raw + self.faults.force_bias_mv, lo, hi)
        self.history.append((self.now, *self.force))

    def _maybe(self, cob, payload, at, delayable=True):
        if self.faults.drop_probability and self.rng.random() < self.faults.drop_probability:
            return
        if delayable and self.faults.delay_cycles:
            self._delayed.append((self.sync_count + self.faults.delay_cycles, cob, payload))
            return
        self.send(cob, payload, at)

    def _send_cycle(self, at):
        for due, cob, payload in [x for x in self._delayed if x[0] <= self.sync_count]:
            self.send(cob, payload, at)
        self._delayed = [x for x in self._delayed if x[0] > self.sync_count]
        frames = []
        for drive in self.drives.values():
            frames += drive.tpdos(sync=True)
        for cob, payload in sorted(frames):                       # arbitration: lowest COB-ID first
            self._maybe(cob, payload, at)
        self._send_sensor_node(at)

    def _send_sensor_node(self, at):
        send_sensor_node(self, at)

    def start_wall(self):
        """The run starts (after bring-up and homing): the scenario's wall motion starts from its t = 0."""
        with self._lock:
            self.wall_t0 = self.now

    def run_for(self, seconds: float):
        """Lock-step only: let the drives' clock run without SYNC (as when the master is gone)."""
        with self._lock:
            for _ in range(int(round(seconds / self.period))):
                self._tick()

    def summary(self) -> dict:
        """What the drives did, for a process watching the bench from outside."""
        return {"now": self.now, "sync_count": self.sync_count, "last_master_frame": self.last_master_frame,
                "bus_bits": self.bus_bits, "errors": self.errors,
                "drives": {n: {"state": d.state.value, "quick_stop_at": d.quick_stop_at, "master_lost_at": d.master_lost_at,
                               "fault": d.fault_code, "referenced": d.referenced, "velocity_rpm": d.velocity}
                           for n, d in self.drives.items()}}

    def close(self):
        self._closed = True
        self.network.disconnect()
