"""An emulated bench on python-can's virtual bus: three software EPOS2 nodes and a sensor node
backed by the simulated plant, so the hardware station and the controller run over CAN with no
hardware (tests, ``ropeclean bench --emulate``).

Each drive is a canopen ``LocalNode`` with the project's object dictionary (``hardware/``): it
answers the master's SDO configuration and NMT commands as a drive does. On each SYNC the bench
takes over the RPDO set-points, steps the CiA 402 state machine of each drive and the plant (the
linear station's discrete model, ``station.linear``: the identified Pn per side, servo and
contact, with exact kinematics), then sends each drive's TPDOs, the sensor node's DBC frames
and, every heartbeat period, the heartbeats. Time is the SYNC count: the bench runs as fast as
its master sends SYNC, so tests need not wait in real time.

Faults can be injected (``inject``): EMCY + FAULT, heartbeat loss, lost or delayed frames, no
SDO answers, bus errors, and stuck, out-of-range or obstacle sensor readings.
"""

from __future__ import annotations

import dataclasses
import math
import struct
import threading
import uuid

import numpy as np

from .. import kinematics
from ..brush import BrushConfig
from ..disturbances import Disturbance
from ..sensors import ir_distances
from . import ds402
from .calibration import ScrewEncoder, ir_volts
from .pdo import RPDO1, TPDO1, TPDO2, VELOCITY_MODE, cob_ids


@dataclasses.dataclass
class Faults:
    """What is wrong on the emulated bench now (all off by default)."""

    emcy_node: int | None = None        # node that went to FAULT with ``emcy_code``
    emcy_code: int = 0x8611             # following error
    heartbeat_lost: set = dataclasses.field(default_factory=set)   # nodes that stopped beating
    drop_probability: float = 0.0       # chance a TPDO / sensor frame is lost
    delay_cycles: int = 0               # TPDOs sent this many SYNCs late
    sdo_silent: bool = False            # drives stop answering SDO
    stuck_force: bool = False           # load-cell readings freeze
    force_out_of_range: bool = False    # analog input at its rail
    ir_obstacle: float | None = None    # m: an obstacle this close in front of IR sensor 1
    force_bias_mv: float = 0.0          # added to both load-cell readings (a spike beyond capacity)
    bus_error: bool = False             # error frames on the bus


class EmulatedDrive:
    def __init__(self, network, node_id, od_path):
        self.node_id = node_id
        self.local = network.create_node(node_id, str(od_path))
        # canopen's LocalNode would produce heartbeats on a wall-clock timer once 0x1017 is set;
        # the bench produces them itself, counted in SYNCs, so that time is the bench's.
        self.local.nmt.start_heartbeat = lambda *args, **kwargs: None
        self.local.nmt.update_heartbeat = lambda *args, **kwargs: None
        self.cobs = cob_ids(node_id)
        self.state = ds402.State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.previous_controlword = 0
        self.setpoint = 0
        self.fault_code = None
        self.last_beat = 0
        self.local.add_write_callback(self._on_write)
        network.subscribe(self.cobs["rpdo1"], self._on_rpdo)

    def _on_write(self, index, subindex, od, data):
        if index == 0x6060:   # the EPOS2 shows the mode it was set to
            self.local.set_data(0x6061, 0, data, check_writable=False)

    def _on_rpdo(self, can_id, data, timestamp):
        if len(data) >= RPDO1.size:
            self.controlword, self.setpoint = RPDO1.unpack_from(bytes(data))

    @property
    def mode(self) -> int:
        return struct.unpack("<b", self.local.get_data(0x6060, 0)[:1])[0]

    @property
    def operational(self) -> bool:
        return self.local.nmt.state == "OPERATIONAL"

    def heartbeat_ms(self) -> int:
        return struct.unpack("<H", self.local.get_data(0x1017, 0)[:2])[0]

    def step(self):
        edge = bool(self.controlword & 0x80) and not (self.previous_controlword & 0x80)
        if self.fault_code is not None:
            self.state = ds402.State.FAULT
            if edge:
                self.fault_code = None
                self.state = ds402.State.SWITCH_ON_DISABLED
        else:
            self.state = ds402.next_state(self.state, self.controlword, edge)
        self.previous_controlword = self.controlword

    @property
    def enabled(self) -> bool:
        return self.state == ds402.State.OPERATION_ENABLED and self.operational

    @property
    def statusword(self) -> int:
        return ds402.STATUSWORD[self.state]


class EmulatedBench:
    """The bench: drives, sensor node and plant on a private virtual CAN channel.

    Parameters
    ----------
    bench : BenchConfig
    station_config : StationConfig of the simulated plant behind the bench (kind is ignored:
        the linear station's model is used).
    disturbance : wall motion (``sim.wall_offset``) over bench time.
    """

    def __init__(self, bench, station_config=None, disturbance: Disturbance | None = None,
                 load_cell_bias_mv=(35.0, -20.0), seed: int = 0):
        import can
        import canopen
        import cantools

        from ..station import StationConfig
        from ..station.linear import _plant_system

        self.bench = bench
        self.channel = f"{bench.channel}-{uuid.uuid4().hex[:8]}"
        self.config = station_config or StationConfig(kind="linear")
        self.config = dataclasses.replace(self.config, kind="linear", time_step=bench.period,
                                          control_period=bench.period)
        self.geom = self.config.load_geometry()
        system = _plant_system(self.config, self.geom, exact=True)
        self._A, self._B, self._f0 = system.A(), system.B(), system.f0()
        self._C, self._D, self._y0 = system.C(), system.D(), system.y0()
        self.x = np.zeros(self._A.shape[0])
        x1, x2 = self.config.initial_pose
        self.h0 = np.array(kinematics.ends_from_pose(self.geom, x1, x2))
        self.q = np.array(kinematics.inverse(self.geom, x1, x2))
        self.q_cmd = self.q.copy()
        self.disturbance = disturbance or Disturbance()
        self.brush = BrushConfig(preset=self.config.brush.preset, amplitude=self.config.brush.amplitude)
        self.brush_angle = 0.0
        d = bench.drives
        self.encoder = ScrewEncoder(d.encoder_pulses, d.gear_ratio, d.lead)
        self.bias = np.asarray(load_cell_bias_mv, float)
        self.rng = np.random.default_rng(seed)
        self.faults = Faults()
        self.ir_mounts = self.config.ir.mounts
        self.sync_count = 0
        self.force = np.full(2, self.config.initial_force)
        self.history = []
        self._delayed = []
        self._lock = threading.Lock()
        # Lock-step support: which COB-IDs went out for the last SYNC, and when it was done.
        self.sent = set()
        self.cycle_done = threading.Event()
        self.network = canopen.Network()
        self.network.connect(interface="virtual", channel=self.channel, receive_own_messages=False)
        od = bench.resolve(d.object_dictionary)
        self.drives = {n: EmulatedDrive(self.network, n, od) for n in (*d.screw_nodes, d.brush_node)}
        self.dbc = cantools.database.load_file(str(bench.resolve(bench.sensor_node.dbc)))
        self.network.subscribe(0x80, self._on_sync)
        self._can = can
        self._drop_sdo = {n: drive.local.sdo.on_request for n, drive in self.drives.items()}

    # --- the master connects here ----------------------------------------------------------------
    def connect_master(self):
        """A canopen Network for the master side, on the bench's channel."""
        import canopen
        network = canopen.Network()
        network.connect(interface="virtual", channel=self.channel, receive_own_messages=False)
        return network

    def inject(self, **changes):
        """Set fault fields (see ``Faults``); ``emcy_node`` also sends the EMCY at once."""
        with self._lock:
            for key, value in changes.items():
                if not hasattr(self.faults, key):
                    raise ValueError(f"unknown fault {key!r}")
                setattr(self.faults, key, value)
            if changes.get("emcy_node") is not None:
                drive = self.drives[changes["emcy_node"]]
                drive.fault_code = self.faults.emcy_code
                drive.state = ds402.State.FAULT
                payload = struct.pack("<HB5s", self.faults.emcy_code, 0x01, b"\0" * 5)
                self.network.send_message(drive.cobs["emcy"], payload)
            for n, drive in self.drives.items():   # a silent drive: nobody serves its SDO requests
                self.network.unsubscribe(drive.cobs["sdo_rx"])
                if not self.faults.sdo_silent:
                    self.network.subscribe(drive.cobs["sdo_rx"], self._drop_sdo[n])
            if self.faults.bus_error:
                self.network.bus.send(self._can.Message(is_error_frame=True, arbitration_id=0x20000004,
                                                        data=bytes(8), is_extended_id=True))

    # --- one bench cycle per SYNC ----------------------------------------------------------------
    def _on_sync(self, can_id, data, timestamp):
        with self._lock:
            self.sent = set()
            self.sync_count += 1
            self._step_plant()
            self._send_frames()
        self.cycle_done.set()

    def _send(self, cob, payload):
        self.sent.add(cob)
        self.network.send_message(cob, payload)

    def _step_plant(self):
        d = self.bench.drives
        T = self.bench.period
        t = self.sync_count * T
        for drive in self.drives.values():
            drive.step()
        screws = [self.drives[n] for n in d.screw_nodes]
        for i, drive in enumerate(screws):
            if drive.enabled:
                self.q_cmd[i] = self.encoder.to_metres(drive.setpoint)
            else:
                self.q_cmd[i] = self.q[i]   # servo off: the self-locking screw holds the nut
        brush = self.drives[d.brush_node]
        rpm = brush.setpoint if brush.enabled and brush.mode == VELOCITY_MODE else 0.0
        self.brush_angle += rpm / d.brush_gear_ratio * 2 * math.pi / 60 * T
        e = self.brush.amplitudes * math.sin(self.brush_angle)
        try:
            h = np.array(kinematics.ends_from_nuts(self.geom, *self.q_cmd))
        except ValueError:
            h = self.h0.copy()
        wall = self.disturbance.evaluate([t])[0]
        u = np.r_[h - self.h0, wall, e]
        y = self._C @ self.x + self._D @ u + self._y0
        self.x = self._A @ self.x + self._B @ u + self._f0
        self.q, qdot, self.force, self.pose_and_wall = y[0:2], y[2:4], y[4:6], y[6:10]
        self.qdot = qdot
        self.history.append((t, *self.force))

    def _maybe_send(self, cob, payload, delayable=True):
        if self.faults.drop_probability and self.rng.random() < self.faults.drop_probability:
            return
        if delayable and self.faults.delay_cycles:
            self._delayed.append((self.sync_count + self.faults.delay_cycles, cob, payload))
            return
        self._send(cob, payload)

    def _send_frames(self):
        for due, cob, payload in [x for x in self._delayed if x[0] <= self.sync_count]:
            self._send(cob, payload)
        self._delayed = [x for x in self._delayed if x[0] > self.sync_count]
        d = self.bench.drives
        lc = self.bench.load_cells
        if not self.faults.stuck_force:
            self._analog = np.round(self.force / np.asarray(lc.gain) + self.bias + self.rng.normal(0, 0.6, 2))
        analog = np.full(2, 5000.0) if self.faults.force_out_of_range else \
            np.clip(self._analog + self.faults.force_bias_mv, -10000, 4999)
        for i, n in enumerate(d.screw_nodes):
            drive = self.drives[n]
            if not drive.operational:
                continue
            self._maybe_send(drive.cobs["tpdo1"], TPDO1.pack(drive.statusword, self.encoder.to_counts(self.q[i])))
            self._maybe_send(drive.cobs["tpdo2"], TPDO2.pack(self.encoder.to_rpm(self.qdot[i]), int(analog[i]), 0))
        brush = self.drives[d.brush_node]
        if brush.operational:
            self._maybe_send(brush.cobs["tpdo1"], TPDO1.pack(brush.statusword, 0))
            self._maybe_send(brush.cobs["tpdo2"], TPDO2.pack(int(brush.setpoint) if brush.enabled else 0, 0, 0))
        self._send_sensor_node()
        for n, drive in self.drives.items():
            period = max(1, round(drive.heartbeat_ms() * 1e-3 / self.bench.period)) if drive.heartbeat_ms() else 0
            due = period and (self.sync_count - drive.last_beat >= period or drive.last_beat == 0)
            if due and n not in self.faults.heartbeat_lost:
                drive.last_beat = self.sync_count
                state = {"OPERATIONAL": 0x05, "PRE-OPERATIONAL": 0x7F, "STOPPED": 0x04}.get(drive.local.nmt.state, 0x7F)
                self.network.send_message(drive.cobs["heartbeat"], bytes([state]))

    def _send_sensor_node(self):
        x1, x2, f1, f2 = self.pose_and_wall
        dist = ir_distances(self.ir_mounts, x1, x2, (f1, f2))
        if self.faults.ir_obstacle is not None:
            dist[0] = self.faults.ir_obstacle
        ir = self.bench.ir
        volts = np.clip(ir_volts(np.maximum(dist, 0.03), ir.k, ir.v0), 0.0, 5.0)
        frame = self.dbc.get_message_by_name("IrSensors")
        self._maybe_send(frame.frame_id, frame.encode({f"ir_{i + 1}": round(float(v), 3) for i, v in enumerate(volts)}))
        if self.bench.load_cells.source == "sensor_node":
            cells = self.dbc.get_message_by_name("LoadCells")
            self._maybe_send(cells.frame_id, cells.encode({"force_1": float(np.clip(self.force[0], -327, 327)),
                                                           "force_2": float(np.clip(self.force[1], -327, 327))}))

    def close(self):
        self.network.disconnect()
