"""The hardware station: EPOS2 drives, load cells and IR sensors on CAN behind the port contract.

``build_hardware_station(config)`` returns a Diagram with the non-``sim.`` ports of the contract.
Its ``can_io`` system does all I/O in one periodic event at the bench's control rate: SYNC, then
the nut set-points into the screws' RPDOs (and the brush speed when it changes) and the master's
heartbeat; the TPDOs of that SYNC, counts, rpm and mV turned into SI with the calibrations of
``hardware/bench.yaml``. It raises ``station.status`` (codes of ``station.Status``) on a drive
FAULT, EMCY, a restart or a drive that left OPERATION ENABLED, a heartbeat older than its timeout,
error frames beyond their threshold or bus-off, stale samples and readings at the input's rail.
Bring-up (``start``) is ``bringup.bring_up``; the stop (``stop``): retract, quick stop and then
disable voltage, each with SYNC until every statusword shows it, the drives' watch on the master
off, NMT pre-operational. With ``hardware.emulate`` an ``EmulatedBench`` sits behind the bus.
"""

from __future__ import annotations

import logging
import math
import threading
import time

import cantools
import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from ..config import ConfigError
from ..model.units import rad_s_to_rpm
from ..physics import kinematics
from ..physics.kinematics import Geometry
from ..status import Status
from . import ds402
from .bringup import bring_up
from .bus import BusMonitor, check_budget
from .config import BenchConfig
from .diagnosis import fault_report
from .epos2 import DriveError, DriveSilent, Epos2Drive
from .host_timing import HostTooSlow, explain  # noqa: F401 - raised at bring-up, named here for the runner
from .network import CHECK, BenchUnreachable, bench_where, open_network  # noqa: F401 - the bench's bus
from .shutdown import stop
from .pdo import RPDO_BASE, brush_every, brush_layout, screw_layout
from .scaling import ScrewEncoder, ir_distance

log = logging.getLogger(__name__)

STATE = {"position": slice(0, 2), "velocity": slice(2, 4), "force": slice(4, 6), "ir": slice(6, 10),
         "status": slice(10, 11)}
RAIL_MARGIN_MV = 10.0                  # a reading this close to either end of the input range is at the rail
TPDO_WAIT = 0.75                       # share of the period the station waits for the screws' TPDOs
KICK_GRACE = 0.5                       # s the master's heartbeat outlives the last sign of life of its loop


class CanIo(LeafSystem):
    def __init__(self, bench: BenchConfig, network, initial_position, geometry=None, peer=None):
        super().__init__()
        self.bench = bench
        self._geometry = geometry
        self.peer = peer
        # emulated in lock-step: wait for what the peer sent, not the clock
        self.lockstep = peer is not None and peer.clock == "sync"
        self.pipelined = bench.pipelined and not self.lockstep
        self.budget = check_budget(bench)
        d = bench.drives
        od = str(bench.resolve(d.object_dictionary))
        self.network = network
        self.encoder = ScrewEncoder(d.encoder_pulses, d.gear_ratio, d.lead)
        self.screws = [Epos2Drive(network, n, od, screw_layout(), d, f"screw {i + 1}")
                       for i, n in enumerate(d.screw_nodes)]
        self.brush = Epos2Drive(network, d.brush_node, od, brush_layout(bench.period), d, "brush")
        self.drives = self.screws + [self.brush]
        for drive in self.drives:
            drive.keepalive = self.beat
        self.brush_every = brush_every(bench.period)
        self.monitor = BusMonitor(network.bus, bench.limits.max_error_frames, bench.limits.error_window)
        network.notifier.add_listener(self.monitor)
        self.ir_volts = np.full(4, np.nan)
        self.dbc = cantools.database.load_file(str(bench.resolve(bench.sensor_node.dbc)))
        listened = {base + n for base in RPDO_BASE for n in (*d.screw_nodes, d.brush_node)}
        for name in ("IrSensors", "LoadCells"):
            frame = self.dbc.get_message_by_name(name)
            if frame.frame_id in listened:
                raise ConfigError(f"{bench.sensor_node.dbc}: {name} goes out on 0x{frame.frame_id:03X}, a drive's "
                                  "RxPDO COB-ID: a drive would take it as a command")
            network.subscribe(frame.frame_id, self._on_sensor_frame)
        self.sensor_force = np.full(2, np.nan)
        self.offset_mv = np.zeros(2)
        self.sync = 0
        self.stale_cycles = 0
        self.same_cycles = 0
        self.last_analog = None
        self.last_position = None
        self.emcy_seen = 0
        self.brush_rpm = None
        self._brush_cw = None
        self.last_beat = -math.inf
        self.alive_until = 0.0
        self._heart, self._heart_stop = None, False
        self.heartbeat_gap = 0.0               # s, the longest the master's heartbeat thread went quiet
        self.initial_position = list(initial_position)
        self.last_setpoint = [self.encoder.to_counts(q) for q in initial_position]
        self.stop_report = ""
        self._command = self.DeclareVectorInputPort("ball_screw.position_command", 2)
        self._brush = self.DeclareVectorInputPort("brush.speed_command", 1)
        # Bring the drives up and read once now, so that the default state is a real measurement:
        # the controller latches its operating point from it at initialisation.
        try:
            initial = self.start()
        except BaseException as err:   # Ctrl-C or an error while enabling: stop what was started
            err.stop_report = self.stop()
            raise
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(bench.period, 0.0, self.Cycle)
        self.DeclareStateOutputPort("state", self._state)

    def _on_sensor_frame(self, can_id, data, timestamp):
        message = self.dbc.get_message_by_frame_id(can_id)
        values = message.decode(bytes(data))
        if message.name == "IrSensors":
            self.ir_volts = np.array([values[f"ir_{i + 1}"] for i in range(4)])
        else:
            self.sensor_force = np.array([values["force_1"], values["force_2"]])

    # --- one bus cycle ------------------------------------------------------------------------------
    def send_sync(self, setpoints, brush_rpm):
        """The first half of a bus cycle: SYNC, then the screws' RPDOs (the brush's when it changes
        and every ``brush_every``) and the master's heartbeat when due. The set-points act at the
        next SYNC: one period after this one, whatever order the adapter sends queued frames in."""
        self.sync += 1
        for drive in self.drives:
            drive.arm(self.sync)
        if self.lockstep and self.peer is not None:
            self.peer.cycle_done.clear()
        self.network.sync.transmit()
        self.sync_sent_at = time.perf_counter()
        for drive, sp in zip(self.screws, setpoints):
            drive.setpoint = sp
            drive.send_rpdo()
        if brush_rpm != self.brush_rpm or self.sync % self.brush_every == 0 or \
                self.brush.controlword != self._brush_cw:
            self.brush.setpoint, self.brush_rpm, self._brush_cw = brush_rpm, brush_rpm, self.brush.controlword
            self.brush.send_rpdo()
        self.beat()

    def collect(self, timeout: float) -> bool:
        """The second half: wait for the screws' TPDOs of the last SYNC (at most ``timeout`` after
        it went out). True if all arrived; one that comes after its wait is discarded when it comes."""
        if self.lockstep and self.peer is not None:
            self.peer.cycle_done.wait(2.0)
            sent = self.peer.sent
            for drive in self.screws:           # what the peer sent has arrived (fresh or late)
                if drive.tpdo_cob in sent:
                    drive.wait_arrival(2.0)
            return all([drive.wait_fresh(0.0) for drive in self.screws])
        deadline = self.sync_sent_at + timeout
        return all([drive.wait_fresh(max(0.0, deadline - time.perf_counter())) for drive in self.screws])

    def exchange(self, setpoints, brush_rpm, timeout: float | None = None) -> bool:
        """One bus cycle: ``send_sync`` then ``collect`` (``TPDO_WAIT`` of the period, or ``timeout``)."""
        self.send_sync(setpoints, brush_rpm)
        return self.collect(TPDO_WAIT * self.bench.period if timeout is None else timeout)

    def beat(self):
        """Keep the master's heartbeat going. In lock-step it is sent here when due (bench time); on a
        paced bus a thread sends it every ``master_heartbeat_ms`` for as long as this is called at
        least every ``KICK_GRACE`` s (each cycle, and between SDO transfers at bring-up): when the
        process dies or its loop hangs, the heartbeat stops and the drives quick-stop by themselves."""
        if self.lockstep:
            now = self.sync * self.bench.period
            if now - self.last_beat >= self.bench.drives.master_heartbeat_ms * 1e-3 - 1e-9:
                self.last_beat = now
                self._send_heartbeat()
            return
        self.alive_until = time.perf_counter() + KICK_GRACE
        if self._heart is None:
            self._heart = threading.Thread(target=self._heartbeat_loop, daemon=True, name="master-heartbeat")
            self._heart.start()

    def _send_heartbeat(self):
        self.network.send_message(0x700 + self.bench.drives.master_node_id, bytes([0x05]))

    def _heartbeat_loop(self):
        period = self.bench.drives.master_heartbeat_ms * 1e-3
        last = None
        while not self._heart_stop:
            now = time.perf_counter()
            if now < self.alive_until:
                try:
                    self._send_heartbeat()
                except Exception:  # noqa: BLE001 - a closed bus ends the heartbeat
                    return
                if last is not None:
                    self.heartbeat_gap = max(self.heartbeat_gap, now - last)
                last = now
            else:
                last = None
            time.sleep(period)

    @property
    def pipelined_wait(self) -> float:
        """s after a SYNC that its answers are waited for on the pipelined path."""
        return (1.0 + TPDO_WAIT) * self.bench.period

    def run_cycle(self, setpoints, brush_rpm) -> bool:
        """One bus cycle of the run. Pipelined: the answers to the last cycle's SYNC came while the
        controller computed: take them, then send this cycle's SYNC and set-points and return (one
        period more of measurement delay); otherwise ``exchange``. True if the answers were fresh."""
        if self.pipelined:
            fresh = self.collect(self.pipelined_wait)
            self.send_sync(setpoints, brush_rpm)
            return fresh
        return self.exchange(setpoints, brush_rpm)

    def step(self, setpoints, brush_rpm=None) -> bool:
        """One cycle of the bring-up or the stop: ``exchange``, then on a paced bus the rest of the
        period slept, so that ramps and timeouts counted in cycles keep wall time (the drives move on
        their own clock; unpaced, the cycles ran as fast as the TPDOs came back)."""
        started = time.perf_counter()
        rpm = (self.brush_rpm or 0) if brush_rpm is None else brush_rpm
        fresh = self.exchange(setpoints, rpm, timeout=self._bring_up_wait)
        rest = 0.0 if self.lockstep else self.bench.period - (time.perf_counter() - started)
        time.sleep(max(rest, 0.0))
        return fresh

    def _cycles(self, n: int, setpoints=None, until=None):
        """Up to ``n`` bus cycles (``step``) holding ``setpoints`` (default: the last) until ``until()``."""
        for _ in range(n):
            self.step(setpoints or self.last_setpoint)
            if until is not None and until():
                return True
        return until is None

    def _ramp_to(self, target_counts, cycles: int, speed: float | None = None):
        """Set-points stepped toward ``target_counts`` at ``speed`` (default: the nut-speed limit)."""
        speed = self.bench.limits.max_nut_speed if speed is None else speed
        step = max(1, self.encoder.to_counts(speed * self.bench.period))
        current = list(self.last_setpoint)
        for _ in range(cycles):
            current = [c + max(-step, min(step, t - c)) for c, t in zip(current, target_counts)]
            self.last_setpoint = current
            self.step(current)
            if current == list(target_counts):
                return True
        return False

    # --- bring-up -------------------------------------------------------------------------------------
    def start(self) -> np.ndarray:
        """``bringup.bring_up``: the first reading; a failure as the heartbeat starved is the host's."""
        try:
            return bring_up(self)
        except DriveError as err:
            raise explain(self, err) from err

    @property
    def _bring_up_wait(self) -> float:
        """TPDO wait at bring-up and stop: generous on a paced bus, where SDO traffic shares it."""
        return 0.05 if self.lockstep else max(TPDO_WAIT * self.bench.period, 0.005)

    @property
    def geometry(self):
        return getattr(self, "_geometry", None) or Geometry.default()

    # --- readings --------------------------------------------------------------------------------------
    def _read(self, fresh: bool):
        b = self.bench
        status = 0
        q = np.array([self.encoder.to_metres(s.sample.position) for s in self.screws])
        v = np.zeros(2) if self.last_position is None or not fresh else (q - self.last_position) / b.period
        if fresh:
            self.last_position = q
        analog = np.array([s.sample.analog[0] for s in self.screws], float)
        lo, hi = b.load_cells.analog_range_mv
        if b.load_cells.source == "analog":
            force = np.asarray(b.load_cells.gain) * (analog - self.offset_mv)
            if np.any(analog <= lo + RAIL_MARGIN_MV) or np.any(analog >= hi - RAIL_MARGIN_MV):
                status |= Status.NONFINITE
                force = np.full(2, np.nan)
        else:
            force = self.sensor_force.copy()
        if np.any(np.abs(force) > b.load_cells.capacity):
            status |= Status.OVERLOAD
        # A live load cell always flickers by a count or two: an identical reading for the stale
        # time means the signal is stuck.
        key = tuple(analog.tolist())
        self.same_cycles = self.same_cycles + 1 if key == self.last_analog else 0
        self.last_analog = key
        if b.load_cells.source == "analog" and self.same_cycles * b.period > max(b.limits.stale_timeout, 0.05):
            status |= Status.STALE_SENSOR
        ir = ir_distance(self.ir_volts, b.ir.k, b.ir.v0, b.ir.valid_range)
        self.stale_cycles = 0 if fresh else self.stale_cycles + 1
        if self.stale_cycles * b.period > b.limits.stale_timeout:
            status |= Status.STALE_SENSOR
        for drive in self.drives:
            if drive.sample.statusword & ds402.FAULT_BIT or not drive.enabled_by_master:
                status |= Status.DRIVE_FAULT
            if drive.rebooted:
                status |= Status.COMMUNICATION
            if drive.heartbeat_age(b.period) > b.drives.heartbeat_timeout_factor * b.drives.heartbeat_ms * 1e-3:
                status |= Status.COMMUNICATION
        emcy = sum(len(d.emcy) for d in self.drives)
        if emcy > self.emcy_seen:
            status |= Status.DRIVE_FAULT
        if self.monitor.faulted():
            status |= Status.COMMUNICATION
        return q, v, force, ir, status

    def fault_report(self) -> str:
        """Each drive's trouble in one line (``diagnosis.fault_report``)."""
        return fault_report(self)

    def _write(self, state, reading):
        q, v, force, ir, status = reading
        x = np.concatenate([q, v, force, ir, [float(status)]])
        state.get_mutable_vector(self._state).SetFromVector(x)

    def Cycle(self, context, state):
        q_cmd = self._command.Eval(context)
        omega = float(self._brush.Eval(context)[0])
        setpoints = [self.encoder.to_counts(v) if math.isfinite(v) else last
                     for v, last in zip(q_cmd, self.last_setpoint)]
        self.last_setpoint = setpoints
        rpm = int(round(rad_s_to_rpm(omega) * self.bench.drives.brush_gear_ratio)) if math.isfinite(omega) else 0
        for drive in self.drives:
            drive.hold_controlword()          # never walks a drive back to enabled
        fresh = self.run_cycle(setpoints, rpm)
        previous = int(context.get_discrete_state(self._state).GetAtIndex(STATE["status"].start))
        q, v, force, ir, status = self._read(fresh)
        self._write(state, (q, v, force, ir, status | (previous & ~int(Status.STALE_SENSOR))))

    # --- the stop ---------------------------------------------------------------------------------------
    def stop(self, retract_position=None, cycles: int = 200) -> str:
        """``shutdown.stop``: retract, quick stop, disable; returns (and keeps) a one-line report."""
        return stop(self, retract_position, cycles)


def make(config, meshcat=None):
    """The station registry's entry point on the real CAN bus (emulated: ``emulator.station.make``)."""
    if meshcat is not None:
        raise ValueError("Meshcat shows the multibody station's geometry; the hardware station has none")
    return build_hardware_station(config)


def build_hardware_station(config, bench: BenchConfig | None = None, network=None, peer=None):
    """Diagram of the hardware station for a StationConfig of kind ``hardware``.

    ``network``: the canopen Network (default: opened on the bench's interface); ``peer``: the
    bus's other end when emulated (``clock``, ``cycle_done``, ``sent``, ``start_wall()``, ``close()``:
    waited for in lock-step, closed with the bus). A bench that does not answer raises
    ``BenchUnreachable`` naming the node, the interface and what to check; whatever happens during
    bring-up (Ctrl-C included), the bus is released."""
    bench = bench or BenchConfig.load(config.hardware.bench or "hardware/bench.yaml")
    where = bench_where(bench)
    if network is None:
        network = open_network(bench)
    geom = config.load_geometry()
    q0 = kinematics.inverse(geom, *config.initial_pose)
    builder = DiagramBuilder()
    try:
        io = builder.AddNamedSystem("can_io", CanIo(bench, network, q0, geom, peer))
    except BaseException as err:
        network.disconnect()
        if peer is not None:
            peer.close()
        if isinstance(err, DriveSilent):
            raise BenchUnreachable(f"the bench does not answer on the {where}: {err}; {CHECK}") from err
        raise
    builder.ExportInput(io.get_input_port(0), "ball_screw.position_command")
    builder.ExportInput(io.get_input_port(1), "brush.speed_command")
    names = {"position": "ball_screw.position_measured", "velocity": "ball_screw.velocity_measured",
             "force": "load_cell.force_measured", "ir": "ir.distance_measured", "status": "station.status"}
    # a Demultiplexer copies the slices (a MatrixGain would turn all outputs NaN for one: 0 x NaN = NaN)
    keys = list(STATE)
    demux = builder.AddNamedSystem("readings", Demultiplexer([STATE[k].stop - STATE[k].start for k in keys]))
    builder.Connect(io.get_output_port(0), demux.get_input_port(0))
    for i, key in enumerate(keys):
        builder.ExportOutput(demux.get_output_port(i), names[key])
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return diagram
