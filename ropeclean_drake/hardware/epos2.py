"""EPOS2 70/10 driver on ``canopen`` over python-can (thesis Sec. 2.2.3: three EPOS2 on CAN).

Boot: NMT pre-operational, SDO configuration (mode of operation written to 0x6060 and read
back from 0x6061 directly: canopen's ``BaseNode402.op_mode`` cannot name the EPOS2's negative
modes), producer heartbeat, the PDO mapping of ``pdo``, NMT operational, then the CiA 402
state machine to OPERATION ENABLED. Each control cycle the owner writes the set-point
(``set_position`` / ``set_velocity``), sends SYNC, and reads what the TPDOs brought. EMCY
messages are decoded and latched; the drive's heartbeat is consumed with a timeout; the fault
reset is our own sequence (controlword 0x80 edge, then shutdown, switch on, enable), because
canopen's ``reset_from_fault`` mis-times with event-driven TPDOs.
"""

from __future__ import annotations

import dataclasses
import threading

from . import ds402
from .pdo import POSITION_MODE, RPDO1, TPDO1, TPDO2, TPDO1_MAPPING, TPDO2_MAPPING, cob_ids, rpdo1_mapping


class DriveError(RuntimeError):
    """A drive could not be brought up or answered wrongly."""


@dataclasses.dataclass
class DriveSample:
    statusword: int = 0
    position: int = 0          # counts
    velocity: int = 0          # rpm
    analog: tuple = (0, 0)     # mV
    stamp: float = -1.0        # SYNC count when received (-1: never)


class Epos2Drive:
    """One EPOS2 node in Position Mode (ball screw) or Velocity Mode (brush)."""

    def __init__(self, network, node_id: int, object_dictionary, mode: int = POSITION_MODE,
                 heartbeat_ms: int = 50, sdo_timeout: float = 0.3, name: str = ""):
        self.network = network
        self.node_id = node_id
        self.mode = mode
        self.name = name or f"epos2@{node_id}"
        self.heartbeat_ms = heartbeat_ms
        self.node = network.add_node(node_id, object_dictionary)
        self.node.sdo.RESPONSE_TIMEOUT = sdo_timeout
        self.node.sdo.MAX_RETRIES = 1   # one attempt (canopen counts down before testing: 0 would retry forever)
        self.cobs = cob_ids(node_id)
        self.sample = DriveSample()
        self.controlword = ds402.SHUTDOWN
        self.setpoint = 0
        self.emcy = []               # (code, description) received, latest last
        self.last_heartbeat = 0      # SYNC count at the last heartbeat (at configuration until the first)
        self.sync_count = 0
        self._lock = threading.Lock()
        self._fresh = threading.Event()
        self._tpdo_seen = set()
        network.subscribe(self.cobs["tpdo1"], self._on_tpdo1)
        network.subscribe(self.cobs["tpdo2"], self._on_tpdo2)
        network.subscribe(self.cobs["heartbeat"], self._on_heartbeat)
        self.node.emcy.add_callback(self._on_emcy)

    # --- receive side (python-can notifier thread) ---------------------------------------------
    def _on_tpdo1(self, can_id, data, timestamp):
        if len(data) < TPDO1.size:
            return
        status, position = TPDO1.unpack_from(bytes(data))
        with self._lock:
            self.sample.statusword, self.sample.position = status, position
            self._mark("tpdo1")

    def _on_tpdo2(self, can_id, data, timestamp):
        if len(data) < TPDO2.size:
            return
        velocity, a1, a2 = TPDO2.unpack_from(bytes(data))
        with self._lock:
            self.sample.velocity, self.sample.analog = velocity, (a1, a2)
            self._mark("tpdo2")

    def _mark(self, which):
        self._tpdo_seen.add(which)
        if self._tpdo_seen >= {"tpdo1", "tpdo2"}:
            self.sample.stamp = self.sync_count
            self._fresh.set()

    def _on_heartbeat(self, can_id, data, timestamp):
        self.last_heartbeat = self.sync_count

    def _on_emcy(self, entry):
        self.emcy.append((entry.code, ds402.describe_error(entry.code)))

    # --- configuration ---------------------------------------------------------------------------
    def _sdo_write(self, index, sub, value):
        try:
            if sub is None:
                self.node.sdo[index].raw = value
            else:
                self.node.sdo[index][sub].raw = value
        except Exception as err:  # canopen raises SdoCommunicationError / SdoAbortedError
            raise DriveError(f"{self.name} (node {self.node_id}): SDO write 0x{index:04X}/{sub or 0} failed: {err}") from err

    def _sdo_read(self, index, sub=None):
        try:
            return self.node.sdo[index].raw if sub is None else self.node.sdo[index][sub].raw
        except Exception as err:
            raise DriveError(f"{self.name} (node {self.node_id}): SDO read 0x{index:04X}/{sub or 0} failed: {err}") from err

    def _map(self, comm, mapping_index, entries, cob):
        self._sdo_write(comm, 1, cob | 0x80000000)      # disable while mapping
        self._sdo_write(mapping_index, 0, 0)
        for k, entry in enumerate(entries, start=1):
            self._sdo_write(mapping_index, k, entry)
        self._sdo_write(mapping_index, 0, len(entries))
        self._sdo_write(comm, 2, 1)                     # synchronous, every SYNC
        self._sdo_write(comm, 1, cob)                   # enable

    def configure(self):
        """NMT pre-operational, mode, heartbeat and PDO mapping, NMT operational."""
        self.node.nmt.send_command(0x80)                # enter pre-operational
        self._sdo_write(0x6060, None, self.mode)
        shown = self._sdo_read(0x6061)
        if shown != self.mode:
            raise DriveError(f"{self.name}: mode of operation reads back {shown}, wanted {self.mode}")
        self._sdo_write(0x1017, None, self.heartbeat_ms)
        self._map(0x1400, 0x1600, rpdo1_mapping(self.mode), self.cobs["rpdo1"])
        self._map(0x1800, 0x1A00, TPDO1_MAPPING, self.cobs["tpdo1"])
        self._map(0x1801, 0x1A01, TPDO2_MAPPING, self.cobs["tpdo2"])
        self.node.nmt.send_command(0x01)                # start (operational)
        self.last_heartbeat = self.sync_count           # the timeout runs from here

    # --- cyclic ------------------------------------------------------------------------------------
    def send_rpdo(self):
        self.network.send_message(self.cobs["rpdo1"], RPDO1.pack(self.controlword & 0xFFFF, int(self.setpoint)))

    def arm(self, sync_count: int):
        """Called just before SYNC: the next TPDO pair belongs to this cycle."""
        self.sync_count = sync_count
        self._tpdo_seen = set()
        self._fresh.clear()

    def wait_fresh(self, timeout: float) -> bool:
        return self._fresh.wait(timeout)

    @property
    def state(self) -> ds402.State:
        return ds402.decode(self.sample.statusword)

    def command_towards_enabled(self):
        """One step of the CiA 402 ladder toward OPERATION ENABLED (call once per cycle)."""
        state = self.state
        if state in (ds402.State.FAULT, ds402.State.FAULT_REACTION_ACTIVE):
            return
        self.controlword = {ds402.State.SWITCH_ON_DISABLED: ds402.SHUTDOWN,
                            ds402.State.READY_TO_SWITCH_ON: ds402.SWITCH_ON,
                            ds402.State.SWITCHED_ON: ds402.ENABLE_OPERATION,
                            ds402.State.OPERATION_ENABLED: ds402.ENABLE_OPERATION}.get(state, ds402.SHUTDOWN)

    def fault_reset_step(self, phase: int) -> int:
        """Our fault reset: phase 0 writes 0x00, phase 1 the 0x80 edge, then the ladder. Returns next phase."""
        if phase == 0:
            self.controlword = ds402.DISABLE_VOLTAGE
            return 1
        if phase == 1:
            self.controlword = ds402.FAULT_RESET
            return 2
        self.command_towards_enabled()
        return 2

    def disable(self):
        self.controlword = ds402.DISABLE_VOLTAGE
        self.send_rpdo()

    def heartbeat_age(self, period: float) -> float:
        """Seconds of bench time since the last heartbeat, or since configuration before the first."""
        return (self.sync_count - self.last_heartbeat) * period
