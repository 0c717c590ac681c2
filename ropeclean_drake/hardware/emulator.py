"""An adversarial emulated bench on python-can's virtual bus: three software EPOS2 nodes and a
sensor node backed by the simulated plant, so that the hardware station runs over CAN with no
hardware (tests, ``ropeclean bench --emulate``), and so that it fails where a real drive would.

What makes it adversarial (issue 11): each drive is a canopen ``LocalNode`` built from an EDS (the
maker's, or the project's subset of it, defaults included), and
- decodes RPDOs and encodes TPDOs by the mapping and COB-IDs *written into its object dictionary*,
  with the maker's defaults until the master changes them (four RxPDOs valid, TxPDO1 asynchronous),
  a length check (EMCY 0x8210), synchronous (taken over at SYNC) and asynchronous transmission;
- evaluates the controlword when it changes (RPDO taken over or SDO) by CiA 402's transitions, so
  that a master that steps its controlword along the ladder walks a quick-stopped drive back;
- consumes the master's heartbeat (0x1016) on its own clock and reacts with 0x6007 (quick stop, ...);
- has an un-referenced encoder (0 at power-up) until Homing Mode finds the hard stop (methods -3, -4
  and 35), software position limits (0x607D), speed and acceleration limits (0x607F, 0x60C5), a
  following-error fault (0x6065) with its fault reaction, Profile Velocity Mode ramps for the brush;
- with ``clock="wall"``, runs on its own real-time clock with the bus modelled: every frame takes
  its bits at the bitrate, in arbitration order, and the drives answer SYNC after a latency.

``clock="sync"`` (lock-step) advances time by one period per SYNC, for fast tests.
Faults can be injected (``inject``): see ``Faults``.
"""

from __future__ import annotations

import dataclasses
import math
import struct
import threading
import time
import uuid
from pathlib import Path

import logging

import numpy as np

from .. import kinematics
from ..brush import BrushConfig
from ..disturbances import Disturbance
from ..sensors import ir_distances
from ..station.monitor import nut_travel
from . import ds402
from .calibration import ScrewEncoder, ir_volts
from .pdo import COB_INVALID, HOMING_MODE, POSITION_MODE, PROFILE_VELOCITY_MODE, frame_bits

log = logging.getLogger(__name__)
CAN_ERR_BUSOFF = 0x40          # SocketCAN error class bits (linux/can/error.h)
CAN_ERR_CRTL = 0x04
DRIVE_LATENCY = 100e-6         # s from the end of SYNC to a drive's first TPDO on the bus


@dataclasses.dataclass
class Faults:
    """What is wrong on the emulated bench now (all off by default)."""

    emcy_node: int | None = None        # node that went to FAULT with ``emcy_code``
    emcy_code: int = 0x8611             # following error
    quick_stop_node: int | None = None  # node that quick-stopped by itself (its quick-stop input)
    heartbeat_lost: set = dataclasses.field(default_factory=set)   # nodes that stopped beating
    drop_probability: float = 0.0       # chance a TPDO / sensor frame is lost
    delay_cycles: int = 0               # TPDOs sent this many SYNCs late
    tpdo_late: float = 0.0              # s of extra latency of every drive TPDO (clock="wall")
    sdo_silent: bool = False            # drives stop answering SDO
    stuck_force: bool = False           # load-cell readings freeze
    force_out_of_range: bool = False    # analog input at its rail
    ir_obstacle: float | None = None    # m: an obstacle this close in front of IR sensor 1
    force_bias_mv: float = 0.0          # added to both load-cell readings (a spike beyond capacity)
    error_frames: int = 0               # this many error frames now (a noisy bus)
    bus_off: bool = False               # the bus goes off: one bus-off error frame, then silence
    obstruction: bool = False           # the nuts are blocked: following error


class EmulatedDrive:
    """One EPOS2 70/10 as its EDS and firmware describe it (see the module doc)."""

    def __init__(self, bench, node_id, od_path, role):
        from canopen.objectdictionary import ODVariable
        self.bench, self.node_id, self.role = bench, node_id, role
        self.local = bench.network.create_node(node_id, str(od_path))
        self._variable = ODVariable
        self._memo = {}
        # canopen's LocalNode would produce heartbeats on its own timer once 0x1017 is set; the
        # bench produces them on its clock.
        self.local.nmt.start_heartbeat = lambda *args, **kwargs: None
        self.local.nmt.update_heartbeat = lambda *args, **kwargs: None
        info = self.local.object_dictionary.device_information
        self.put(0x1018, 1, info.vendor_number or 0)
        self.put(0x1018, 2, info.product_number or 0)
        self.state = ds402.State.SWITCH_ON_DISABLED
        self.previous_controlword = 0
        self.pending = []              # synchronous RPDO data waiting for SYNC: [(index, sub, value)]
        self.fault_code = None
        self.offset_counts = None      # counts = to_counts(q) + offset; set at power-up by the bench
        self.referenced = False
        self.homing = None             # None, or the phase of a running homing
        self.homing_status = 0
        self.demand = None             # m (screws): the position the servo is asked to hold
        self.demand_speed = 0.0
        self.velocity = 0.0            # rpm (brush motor)
        self.master_seen = None        # drive-clock time of the master's last heartbeat
        self.master_lost_at = None
        self.quick_stop_at = None
        self.last_beat = -1.0
        self.sync_counter = {}
        self.last_async = {}
        self.local.add_write_callback(self._on_sdo_write)
        self.local.add_read_callback(self._on_sdo_read)

    # --- object dictionary ------------------------------------------------------------------------
    def _var(self, index, sub):
        obj = self.local.object_dictionary[index]
        return obj if isinstance(obj, self._variable) else obj[sub]

    LIVE = (0x6041, 0x6064, 0x606C, 0x207C)     # read from the drive's state, not stored

    def get(self, index, sub=0) -> int:
        key = (index, sub)
        if key in self._memo:
            return self._memo[key]
        if index in self.LIVE:
            return self.tpdo_values(index, sub)
        try:
            var = self._var(index, sub)
            raw = self.local.get_data(index, sub, check_readable=False)
        except (KeyError, Exception):  # noqa: BLE001 - not in this EDS, or no value: reads as 0
            return 0
        value = self._memo[key] = var.decode_raw(raw) if raw else 0
        return value

    def _on_sdo_read(self, index, subindex, od):
        return self.tpdo_values(index, subindex) if index in self.LIVE else None

    def put(self, index, sub, value):
        var = self._var(index, sub)
        self._memo.pop((index, sub), None)
        self.local.set_data(index, sub, var.encode_raw(int(value)), check_writable=False)

    def _on_sdo_write(self, index, subindex, od, data):
        self._memo.clear()
        if index == 0x6060:            # the EPOS2 shows the mode it was set to
            self.local.set_data(0x6061, 0, data, check_writable=False)
        if index == 0x6040:
            self.bench.after_write.append(lambda: self.apply_controlword(od.decode_raw(data)))

    @property
    def mode(self) -> int:
        return self.get(0x6060)

    @property
    def operational(self) -> bool:
        return self.local.nmt.state == "OPERATIONAL"

    @property
    def enabled(self) -> bool:
        return self.state == ds402.State.OPERATION_ENABLED

    # --- PDOs by the written mapping -----------------------------------------------------------------
    def _mapping(self, map_index):
        entries = [self.get(map_index, k) for k in range(1, self.get(map_index, 0) + 1)]
        return [(e >> 16, (e >> 8) & 0xFF, e & 0xFF) for e in entries]

    def on_frame(self, cob, data):
        """A frame on the bus: taken as an RPDO if a valid RxPDO of this drive has its COB-ID."""
        if not self.operational:
            return
        for n in range(4):
            cob_entry = self.get(0x1400 + n, 1)
            if cob_entry & COB_INVALID or cob_entry & 0x7FF != cob:
                continue
            mapping = self._mapping(0x1600 + n)
            size = sum(bits for _, _, bits in mapping) // 8
            if len(data) < size:
                self.bench.emcy(self, 0x8210)
                return
            values, at = [], 0
            for index, sub, bits in mapping:
                var = self._var(index, sub)
                values.append((index, sub, var.decode_raw(bytes(data[at:at + bits // 8]))))
                at += bits // 8
            if self.get(0x1400 + n, 2) <= 240:
                self.pending = values
            else:
                self.apply(values)

    def apply(self, values):
        for index, sub, value in values:
            self.put(index, sub, value)
            if index == 0x6060:
                self.put(0x6061, 0, value)
        for index, _, value in values:
            if index == 0x6040:
                self.apply_controlword(value)

    def take_over(self):
        """SYNC: synchronous RPDO data take effect."""
        if self.pending:
            values, self.pending = self.pending, []
            self.apply(values)

    def apply_controlword(self, controlword):
        """A controlword is a command when it changes (the same word again is no new command)."""
        edge = bool(controlword & 0x80) and not (self.previous_controlword & 0x80)
        if controlword == self.previous_controlword and self.state != ds402.State.SWITCH_ON_DISABLED:
            return
        self.previous_controlword = controlword
        if self.fault_code is not None:
            if edge:
                self.fault_code = None
                self.state = ds402.State.SWITCH_ON_DISABLED
            return
        before = self.state
        self.state = ds402.next_state(self.state, controlword, edge)
        if self.state == ds402.State.QUICK_STOP_ACTIVE and before != self.state:
            self.quick_stop_at = self.bench.now
        if self.state == ds402.State.OPERATION_ENABLED and self.mode == HOMING_MODE and controlword & 0x10 \
                and self.homing is None and not self.homing_status & ds402.HOMING_ATTAINED:
            self.homing = "search"
        if not self.enabled:
            self.homing = None

    def fault(self, code):
        if self.fault_code is None:
            self.fault_code = code
            self.state = ds402.State.FAULT
            self.bench.emcy(self, code)

    def quick_stop(self):
        if self.state == ds402.State.OPERATION_ENABLED:
            self.state = ds402.State.QUICK_STOP_ACTIVE
            self.quick_stop_at = self.bench.now

    @property
    def statusword(self) -> int:
        word = ds402.STATUSWORD[self.state]
        if self.mode == HOMING_MODE:
            word |= self.homing_status
        return word

    def tpdo_values(self, index, sub):
        b = self.bench
        i = b.screw_index(self)
        if index == 0x6041:
            return self.statusword
        if index == 0x6064:
            return b.encoder.to_counts(b.q[i]) + self.offset_counts if i is not None else 0
        if index == 0x606C:
            return b.encoder.to_rpm(b.qdot[i]) if i is not None else int(round(self.velocity))
        if index == 0x207C:
            return int(b.analog[i]) if i is not None and sub == 1 else 0
        return None if index in self.LIVE else self.get(index, sub)

    def tpdos(self, sync: bool):
        """Frames this drive sends now: at SYNC its synchronous TPDOs; otherwise those that changed."""
        out = []
        if not self.operational:
            return out
        for n in range(4):
            cob_entry = self.get(0x1800 + n, 1)
            if cob_entry & COB_INVALID:
                continue
            kind = self.get(0x1800 + n, 2)
            payload = b"".join(self._var(index, sub).encode_raw(int(self.tpdo_values(index, sub)))
                               for index, sub, _ in self._mapping(0x1A00 + n))
            if sync and 1 <= kind <= 240:
                count = self.sync_counter.get(n, 0) + 1
                self.sync_counter[n] = count
                if count % kind == 0:
                    out.append((cob_entry & 0x7FF, payload))
            elif not sync and kind >= 254 and self.last_async.get(n) != payload:
                self.last_async[n] = payload
                out.append((cob_entry & 0x7FF, payload))
        return out

    # --- the drive's own clock ----------------------------------------------------------------------
    def tick(self, dt):
        b = self.bench
        now = b.now
        window = (self.get(0x1016, 1) & 0xFFFF) * 1e-3
        if window and self.master_seen is not None and self.master_lost_at is None and now - self.master_seen > window:
            self.master_lost_at = now
            b.emcy(self, 0x8130)
            action = self.get(0x6007)
            if action == 3:
                self.quick_stop()
            elif action == 2:
                self.state = ds402.State.SWITCH_ON_DISABLED
            elif action == 1:
                self.fault(0x8130)
        period = self.get(0x1017) * 1e-3
        if period and now - self.last_beat >= period - 1e-9 and self.node_id not in b.faults.heartbeat_lost:
            self.last_beat = now
            state = {"OPERATIONAL": 0x05, "PRE-OPERATIONAL": 0x7F, "STOPPED": 0x04}.get(self.local.nmt.state, 0x7F)
            b.send(0x700 + self.node_id, bytes([state]))
        if self.role == "brush":
            self._brush(dt)
        else:
            self._screw(dt)

    def _brush(self, dt):
        target = self.get(0x60FF) if self.enabled and self.mode == PROFILE_VELOCITY_MODE else 0.0
        if self.state == ds402.State.QUICK_STOP_ACTIVE or not self.enabled:
            rate = self.get(0x6085) or 10000
        else:
            rate = self.get(0x6083 if abs(target) > abs(self.velocity) else 0x6084) or 10000
        step = rate * dt
        self.velocity += max(-step, min(step, target - self.velocity))

    def _screw(self, dt):
        b = self.bench
        i = b.screw_index(self)
        q = b.q[i]
        if self.demand is None or not self.enabled:
            self.demand, self.demand_speed = q, 0.0          # servo off or stopped: the screw self-locks
            return
        rpm = b.encoder.rpm_per_metre_per_s
        vmax = (self.get(0x607F) or 25000) / rpm
        amax = (self.get(0x60C5) or 1e9) / rpm
        if self.mode == HOMING_MODE:
            target = self._homing_target(q)
            if target is None:
                return
            vmax = min(vmax, self.get(0x6099, 1) / rpm if self.homing == "search" else self.get(0x6099, 2) / rpm)
        elif self.mode == POSITION_MODE:
            counts = self.get(0x2062)
            lo, hi = self.get(0x607D, 1), self.get(0x607D, 2)
            if not lo <= counts <= hi:
                self.fault(0xFF09)
                return
            target = b.encoder.to_metres(counts - self.offset_counts)
        else:
            return
        # the servo's demand follows the target within the drive's speed and acceleration limits
        # (the output current limit, seen from the nut)
        wanted = max(-vmax, min(vmax, (target - self.demand) / dt))
        v = self.demand_speed + max(-amax * dt, min(amax * dt, wanted - self.demand_speed))
        new = self.demand + v * dt
        if (target - self.demand) * (target - new) <= 0:
            new, v = target, 0.0
        self.demand, self.demand_speed = new, v
        window = b.encoder.to_metres(self.get(0x6065) or 2000)
        self.max_following_error = max(getattr(self, "max_following_error", 0.0), abs(self.demand - q))
        if self.homing is None and abs(self.demand - q) > window:
            self.fault(0x8611)

    def _homing_target(self, q):
        """Homing Mode: home switch (methods 7/23 positive, 11/27 negative speed; the index pulse is
        not emulated), current threshold against the screw's end (-3 positive, -4 negative), or the
        actual position (35). Other methods end in a homing error."""
        b = self.bench
        i = b.screw_index(self)
        method = self.get(0x6098)
        if self.homing is None:
            return self.demand
        if method == 35:
            self._referenced(q)
            return q
        sign = {7: 1.0, 23: 1.0, -3: 1.0, 11: -1.0, 27: -1.0, -4: -1.0}.get(method)
        if sign is None:
            self.homing, self.homing_status = None, ds402.HOMING_ERROR
            return None
        switch = method in (7, 23, 11, 27)
        mark = b.home_switch[i] if switch else b.stops[i][1 if sign > 0 else 0]
        offset = b.encoder.to_metres(self.get(0x607C))
        if self.homing == "search":
            if switch and (q - mark) * sign >= 0:                              # the switch trips
                self.homing, self.demand_speed = "back", 0.0
                return mark
            if not switch and self.demand * sign > mark * sign + 0.0005 and abs(q - mark) < 0.0005:
                self.homing, self.demand, self.demand_speed = "back", q, 0.0   # current threshold reached
                return q
            return mark + sign * 0.01          # on toward the switch or into the stop
        if self.homing == "back":
            target = mark - sign * offset
            if abs(self.demand - target) < 1e-6 and abs(q - target) < 2e-4:
                self._referenced(q)
            return target
        return self.demand

    def _referenced(self, q):
        b = self.bench
        self.offset_counts = self.get(0x2081) - b.encoder.to_counts(q)
        self.referenced, self.homing = True, None
        self.homing_status = ds402.HOMING_ATTAINED | ds402.TARGET_REACHED


class UnilateralPlant:
    """Both sides of the unit behind the bench: per side the pad is the reflected mass m on its
    drive's PID servo (the linear station's identified Pn, ``station.linear``), pressed by a contact
    that can only push: F = max(0, F0 + ke (dh + w) + be (hdot + wdot)). Stepped with ``substeps``
    zero-order-hold steps of the contact-free servo per period, the contact force held over each."""

    def __init__(self, config, geom, h0, period: float, substeps: int = 2):
        import scipy.linalg
        import scipy.signal

        from ..drive import pid_for_loaded_servo
        from ..plant import PAD_RADIUS
        from ..station.common import wall_map
        from ..station.linear import side_plants
        m = config.linear.servo_mass
        self.F0, self.h0 = config.initial_force, np.asarray(h0)
        self.W = wall_map(geom)
        self.dt, self.n = period / substeps, substeps
        blocks_a, blocks_b, k, b = [], [], [], []
        for a1, a0, k_i, b_i in side_plants(config):
            kp, ki, kd = pid_for_loaded_servo(m, k_i, b_i, a1, a0)
            Ac = np.array([[0, 1, 0], [-kp / m, -kd / m, ki / m], [-1, 0, 0]], float)
            Bc = np.array([[0, 0], [kp / m, -1 / m], [1, 0]], float)   # inputs: dh_cmd, contact force above F0
            Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(3), np.zeros((3, 2))), self.dt, "zoh")
            blocks_a.append(Ad), blocks_b.append(Bd), k.append(k_i), b.append(b_i)
        # state [dh1, hdot1, z1, dh2, hdot2, z2]; inputs [dh_cmd1, dh_cmd2, f1, f2]
        self.A = scipy.linalg.block_diag(*blocks_a)
        self.B = np.zeros((6, 4))
        for i, Bd in enumerate(blocks_b):
            self.B[3 * i:3 * i + 3, i], self.B[3 * i:3 * i + 3, 2 + i] = Bd[:, 0], Bd[:, 1]
        self.k, self.b = np.array(k), np.array(b)
        self.face0 = self.h0 + PAD_RADIUS - config.initial_force / self.k
        self.x = np.zeros(6)
        self.w_prev = None

    def faces(self, w):
        return self.face0 - w

    def contact(self, w, wdot):
        return np.maximum(0.0, self.F0 + self.k * (self.x[[0, 3]] + w) + self.b * (self.x[[1, 4]] + wdot))

    def step(self, dh_cmd, wall, brush):
        """One period; returns the pad distances h, their rates, the contact forces and w."""
        w = self.W @ wall + brush
        wdot = np.zeros(2) if self.w_prev is None else (w - self.w_prev) / (self.dt * self.n)
        self.w_prev = w
        u = np.empty(4)
        u[:2] = dh_cmd
        for _ in range(self.n):
            u[2:] = self.contact(w, wdot) - self.F0
            self.x = self.A @ self.x + self.B @ u
        return self.h0 + self.x[[0, 3]], self.x[[1, 4]], self.contact(w, wdot), w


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
                 interface: str = "virtual", channel: str | None = None, auto_wall: bool = False):
        import can
        import canopen
        import cantools

        from ..station import StationConfig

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
        self.network = canopen.Network()
        self.network.connect(interface=interface, channel=self.channel, receive_own_messages=False)
        od = object_dictionary or bench.resolve(d.object_dictionary)
        self.drives = {n: EmulatedDrive(self, n, od, "screw") for n in d.screw_nodes}
        self.drives[d.brush_node] = EmulatedDrive(self, d.brush_node, od, "brush")
        for drive in self.drives.values():              # an incremental encoder reads 0 at power-up
            i = self.screw_index(drive)
            drive.offset_counts = -self.encoder.to_counts(self.q[i]) if i is not None else 0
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

    def screw_index(self, drive):
        nodes = self.bench.drives.screw_nodes
        return nodes.index(drive.node_id) if drive.node_id in nodes else None

    # --- the master connects here ----------------------------------------------------------------
    def connect_master(self):
        """A canopen Network for the master side, on the bench's channel."""
        import canopen
        network = canopen.Network()
        network.connect(interface=self.interface, channel=self.channel, receive_own_messages=False)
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
        q_cmd = np.clip(q_cmd, self._lo, self._hi)
        brush = self.drives[d.brush_node]
        self.brush_angle += brush.velocity / d.brush_gear_ratio * 2 * math.pi / 60 * self.period
        e = self.brush.amplitudes * math.sin(self.brush_angle)
        try:
            self._h = np.array(kinematics.ends_from_nuts(self.geom, *q_cmd))
        except ValueError:       # no assembled pose: the links stay where they last were
            pass
        t = 0.0 if self.wall_t0 is None else self.now - self.wall_t0
        wall = np.asarray(self.disturbance.evaluate([t])[0], float)
        h, hdot, force, w = self.plant.step(self._h - self.h0, wall, e)
        try:
            q = np.array(kinematics.nuts_from_ends(self.geom, *h, check=False))
            pose = kinematics.pose_from_ends(self.geom, *h)
        except ValueError:
            q, pose = self.q, self.pose_and_wall[:2]
        self.q = np.clip(q, self._lo, self._hi)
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
        if self.sync_count % max(1, self.bench.sensor_node.ir_every) == 0:
            x1, x2, f1, f2 = self.pose_and_wall
            dist = ir_distances(self.ir_mounts, x1, x2, (f1, f2))
            if self.faults.ir_obstacle is not None:
                dist[0] = self.faults.ir_obstacle
            ir = self.bench.ir
            volts = np.clip(ir_volts(np.maximum(dist, 0.03), ir.k, ir.v0), 0.0, 5.0)
            frame = self.dbc.get_message_by_name("IrSensors")
            self._maybe(frame.frame_id, frame.encode({f"ir_{i + 1}": round(float(v), 3) for i, v in enumerate(volts)}),
                        at, delayable=False)
        if self.bench.load_cells.source == "sensor_node":
            cells = self.dbc.get_message_by_name("LoadCells")
            self._maybe(cells.frame_id, cells.encode({"force_1": float(np.clip(self.force[0], -327, 327)),
                                                      "force_2": float(np.clip(self.force[1], -327, 327))}), at)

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


def serve(bench, scenario: str, seconds: float, summary_path=None, ready=None) -> dict:
    """Run an emulated bench in this process on the bench's own interface and channel (e.g.
    ``udp_multicast``, which crosses processes), as drives on a real bus would be, for ``seconds``
    or until SIGTERM / Ctrl-C; write ``summary()`` as JSON to ``summary_path``."""
    import json
    import signal

    from ..config import to_dict
    from ..scenarios import load_scenario
    from ..station import StationConfig
    scen = load_scenario(scenario)
    station = StationConfig(kind="linear", initial_force=scen.force_reference)
    station.brush.preset = scen.brush
    emulator = EmulatedBench(bench, station, Disturbance.from_data([to_dict(c) for c in scen.wall]), clock="wall",
                             interface=bench.interface, channel=bench.channel, auto_wall=True)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *a: stop.set())
    if ready is not None:
        ready()
    try:
        stop.wait(seconds)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        summary = emulator.summary()
        emulator.close()
        if summary_path:
            Path(summary_path).write_text(json.dumps(summary, indent=1, default=str))
    return summary
