"""The hardware station: EPOS2 drives, load cells and IR sensors on CAN behind the port contract.

``build_hardware_station(config)`` returns a Diagram with the non-``sim.`` ports of the contract.
Its ``can_io`` system does all I/O in one periodic event at the bench's control rate: write the
nut set-points (and the brush speed) into the RPDOs, send SYNC, wait for that cycle's TPDOs, and
turn counts, rpm and mV into SI with the calibrations of ``hardware/bench.yaml``. It raises
``station.status`` (codes of ``station.Status``) on a drive FAULT or EMCY, a heartbeat older than
its timeout, bus errors, stale samples and readings at the input's rail.
With ``StationConfig.emulate`` it builds an ``EmulatedBench`` behind the bus as well.
"""

from __future__ import annotations

import math

import can
import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from ..station.status import Status
from .calibration import ScrewEncoder, ir_distance
from .config import BenchConfig
from .epos2 import DriveError, Epos2Drive
from .pdo import POSITION_MODE, VELOCITY_MODE

STATE = {"position": slice(0, 2), "velocity": slice(2, 4), "force": slice(4, 6), "ir": slice(6, 10),
         "status": slice(10, 11)}
N_STATE = 11
ANALOG_RAIL_MV = (-9990.0, 4990.0)


class BusMonitor(can.Listener):
    """Error frames and the controller's bus state, which canopen does not report."""

    def __init__(self, bus):
        self.bus = bus
        self.errors = 0

    def on_message_received(self, msg):
        if msg.is_error_frame:
            self.errors += 1

    def faulted(self) -> bool:
        state = getattr(self.bus, "state", can.BusState.ACTIVE)
        return self.errors > 0 or state in (can.BusState.ERROR, can.BusState.PASSIVE)


class CanIo(LeafSystem):
    def __init__(self, bench: BenchConfig, network, initial_position):
        super().__init__()
        self.bench = bench
        d = bench.drives
        od = str(bench.resolve(d.object_dictionary))
        self.network = network
        self.screws = [Epos2Drive(network, n, od, POSITION_MODE, d.heartbeat_ms, d.sdo_timeout, f"screw {i + 1}")
                       for i, n in enumerate(d.screw_nodes)]
        self.brush = Epos2Drive(network, d.brush_node, od, VELOCITY_MODE, d.heartbeat_ms, d.sdo_timeout, "brush")
        self.drives = self.screws + [self.brush]
        for drive in self.drives:
            drive.configure()
        self.encoder = ScrewEncoder(d.encoder_pulses, d.gear_ratio, d.lead)
        self.monitor = BusMonitor(network.bus)
        network.notifier.add_listener(self.monitor)
        self.ir_volts = np.full(4, np.nan)
        import cantools
        self.dbc = cantools.database.load_file(str(bench.resolve(bench.sensor_node.dbc)))
        for name in ("IrSensors", "LoadCells"):
            frame = self.dbc.get_message_by_name(name)
            network.subscribe(frame.frame_id, self._on_sensor_frame)
        self.sensor_force = np.full(2, np.nan)
        self.offset_mv = np.zeros(2)
        self.sync = 0
        self.emulator = None
        self.lockstep = False   # emulated and not paced: wait for what the emulator sent, not the clock
        self.stale_cycles = 0
        self.same_cycles = 0
        self.last_analog = None
        self.emcy_seen = 0
        self.last_setpoint = list(initial_position)
        self._command = self.DeclareVectorInputPort("ball_screw.position_command", 2)
        self._brush = self.DeclareVectorInputPort("brush.speed_command", 1)
        # Bring the drives up and read once now, so that the default state is a real measurement:
        # the controller latches its operating point from it at initialisation.
        try:
            initial = self.start()
        except BaseException:   # Ctrl-C or an error while enabling: disable what was enabled
            self.stop()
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

    def exchange(self, setpoints, brush_rpm, timeout: float | None = None):
        """One bus cycle: RPDOs, SYNC, wait for the TPDOs (half a period, or ``timeout``).
        Returns True if all arrived."""
        self.sync += 1
        for drive, sp in zip(self.drives, list(setpoints) + [brush_rpm]):
            drive.setpoint = sp
            drive.arm(self.sync)
            drive.send_rpdo()
        if self.lockstep and self.emulator is not None:
            self.emulator.cycle_done.clear()
            self.network.sync.transmit()
            self.emulator.cycle_done.wait(2.0)
            sent = self.emulator.sent
            return all(drive.wait_fresh(2.0) if {drive.cobs["tpdo1"], drive.cobs["tpdo2"]} <= sent
                       else drive.wait_fresh(0.0) for drive in self.drives)
        self.network.sync.transmit()
        wait = 0.5 * self.bench.period if timeout is None else timeout
        return all(drive.wait_fresh(wait) for drive in self.drives)

    def start(self) -> np.ndarray:
        """Bring the drives to OPERATION ENABLED holding their positions, tare; the first reading."""
        for _ in range(10):
            for drive in self.drives:
                drive.command_towards_enabled()
            self.exchange([self.screws[i].sample.position for i in range(2)], 0, timeout=0.05)
        held = [self.screws[i].sample.position for i in range(2)]
        self.last_setpoint = held
        lc = self.bench.load_cells
        if lc.tare:
            samples = []
            for _ in range(20):
                self.exchange(held, 0, timeout=0.05)
                samples.append([s.sample.analog[0] for s in self.screws])
            self.offset_mv = np.mean(samples, axis=0)
        else:
            self.offset_mv = np.asarray(lc.offset_mv, float)
        q, v, force, ir, status = self._read(fresh=True)
        return np.concatenate([q, v, force, ir, [float(status)]])

    def _read(self, fresh: bool):
        b = self.bench
        status = 0
        q = [self.encoder.to_metres(s.sample.position) for s in self.screws]
        v = [self.encoder.velocity(s.sample.velocity) for s in self.screws]
        analog = np.array([s.sample.analog[0] for s in self.screws], float)
        if b.load_cells.source == "analog":
            force = np.asarray(b.load_cells.gain) * (analog - self.offset_mv)
            if np.any(analog <= ANALOG_RAIL_MV[0]) or np.any(analog >= ANALOG_RAIL_MV[1]):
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
            if drive.sample.statusword & 0x0008:
                status |= Status.DRIVE_FAULT
            if drive.heartbeat_age(b.period) > b.drives.heartbeat_timeout_factor * b.drives.heartbeat_ms * 1e-3:
                status |= Status.COMMUNICATION
        emcy = sum(len(d.emcy) for d in self.drives)
        if emcy > self.emcy_seen:
            status |= Status.DRIVE_FAULT
        if self.monitor.faulted():
            status |= Status.COMMUNICATION
        return q, v, force, ir, status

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
        rpm = int(round(omega * 60 / (2 * math.pi) * self.bench.drives.brush_gear_ratio)) if math.isfinite(omega) else 0
        for drive in self.drives:
            drive.command_towards_enabled()
        fresh = self.exchange(setpoints, rpm)
        previous = int(context.get_discrete_state(self._state).GetAtIndex(STATE["status"].start))
        reading = self._read(fresh)
        q, v, force, ir, status = reading
        self._write(state, (q, v, force, ir, status | (previous & ~int(Status.STALE_SENSOR))))

    def stop(self, retract_position=None, cycles: int = 200):
        """Orderly stop: move to ``retract_position`` (nut positions), then disable the drives."""
        if retract_position is not None:
            target = [self.encoder.to_counts(q) for q in retract_position]
            step = self.encoder.to_counts(self.bench.limits.max_nut_speed * self.bench.period)
            current = list(self.last_setpoint)
            for _ in range(cycles):
                current = [c + max(-step, min(step, t - c)) for c, t in zip(current, target)]
                self.exchange(current, 0)
                if current == target:
                    break
        for drive in self.drives:
            drive.disable()
            drive.node.nmt.send_command(0x80)


class BenchUnreachable(DriveError):
    """The bench did not answer at bring-up: the interface cannot be opened or a node is silent."""


CHECK = ("check that the drives are powered, the CAN cable is connected and terminated (120 ohm at both "
         "ends), the node ids (bench.yaml drives.screw_nodes, brush_node) and the bitrate")


def build_hardware_station(config):
    """Diagram of the hardware station for a StationConfig of kind ``hardware``.

    A bench that does not answer raises ``BenchUnreachable`` with one line naming the node, the
    interface and what to check; whatever happens during bring-up (Ctrl-C included), the bus is
    released."""
    from .. import kinematics

    bench = BenchConfig.load(config.bench or "hardware/bench.yaml")
    emulator = None
    where = f"interface {bench.interface!r}, channel {bench.channel!r}, {bench.bitrate} bit/s"
    if config.emulate:
        from ..disturbances import Disturbance
        from .emulator import EmulatedBench
        emulator = EmulatedBench(bench, config, Disturbance.from_data(config.emulated_wall or []),
                                 load_cell_bias_mv=bench.load_cells.offset_mv)
        network = emulator.connect_master()
    else:
        import canopen
        network = canopen.Network()
        try:
            network.connect(interface=bench.interface, channel=bench.channel, bitrate=bench.bitrate)
        except Exception as err:  # noqa: BLE001 - python-can raises per-interface types
            raise BenchUnreachable(f"cannot open the CAN {where}: {err}; check the interface name and that the "
                                   "adapter is plugged in and up (e.g. `ip link set can0 up type can bitrate "
                                   f"{bench.bitrate}`)") from err
    geom = config.load_geometry()
    q0 = kinematics.inverse(geom, *config.initial_pose)
    builder = DiagramBuilder()
    try:
        io = builder.AddNamedSystem("can_io", CanIo(bench, network, q0))
    except BaseException as err:
        network.disconnect()
        if emulator is not None:
            emulator.close()
        if isinstance(err, DriveError):
            raise BenchUnreachable(f"the bench does not answer on the {where}: {err}; {CHECK}") from err
        raise
    io.emulator = emulator
    builder.ExportInput(io.get_input_port(0), "ball_screw.position_command")
    builder.ExportInput(io.get_input_port(1), "brush.speed_command")
    names = {"position": "ball_screw.position_measured", "velocity": "ball_screw.velocity_measured",
             "force": "load_cell.force_measured", "ir": "ir.distance_measured", "status": "station.status"}
    # A Demultiplexer copies the slices (a MatrixGain selection would turn every output NaN
    # when one reading is NaN: 0 x NaN = NaN).
    keys = list(STATE)
    demux = builder.AddNamedSystem("readings", Demultiplexer([STATE[k].stop - STATE[k].start for k in keys]))
    builder.Connect(io.get_output_port(0), demux.get_input_port(0))
    for i, key in enumerate(keys):
        builder.ExportOutput(demux.get_output_port(i), names[key])
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return diagram
