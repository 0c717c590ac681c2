"""EPOS2 70/10 driver on ``canopen`` over python-can (thesis Sec. 2.2.3: three EPOS2 on CAN).

Bring-up (``configure``), each write read back, a mismatch refused with the object named:
identity 0x1018 against ``bench.yaml``; a drive found enabled disabled first (``disable_if_enabled``);
motor and sensor data (``commission``: motor type 0x6402 before 0x6410, encoder 0x2210, the
home-switch input 0x2070/0x2071) written, or only verified when ``commissioned``, and the regulator
gains (0x60F6, 0x60F9, 0x60FB) read, logged and verified where given; heartbeat: the drive's own
(0x1017) and its consumer of the master's (0x1016) with the abort connection option 0x6007 = quick
stop, so that a drive quick-stops by itself when the master goes quiet; node guarding off
(0x100C/0x100D); speed, acceleration and quick-stop limits (0x607F, 0x60C5, 0x6085); following
error window (0x6065); the one RPDO and one TPDO of ``pdo`` mapped and every other PDO invalidated.

Enable and stop follow CiA 402: ``enable_step`` walks the state ladder from SWITCH ON DISABLED only;
a drive found in FAULT or QUICK STOP ACTIVE is refused (``reset_faults`` is the operator's action);
once enabled the controlword stays ENABLE OPERATION, and a drive that leaves OPERATION ENABLED
on its own is held there with QUICK STOP, never walked back (``hold_controlword``). A heartbeat
frame with state 0x00 is a boot-up: the drive restarted (``rebooted``), not a sign of life.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time

from canopen.objectdictionary import import_od
from canopen.sdo.exceptions import SdoAbortedError

from . import ds402
from .pdo import COB_INVALID, HOMING_MODE, POSITION_MODE, DriveLayout

log = logging.getLogger(__name__)

ABORT_CONNECTION_QUICK_STOP = 3      # 0x6007 (CiA 402): 1 fault, 2 disable voltage, 3 quick stop
HOME_SWITCH_FUNCTION = 2             # 0x2070: the function number of the home switch (EPOS2 Firmware Specification)
HOME_SWITCH_BIT = 0x0004             # its bit in 0x2071 (state, mask, polarity)
SWITCH_METHODS = {7: 1, 23: 1, 11: -1, 27: -1}    # homing methods on the home switch: their search direction


class DriveError(RuntimeError):
    """A drive could not be brought up or answered wrongly."""


class DriveSilent(DriveError):
    """A drive did not answer an SDO request at all."""


@dataclasses.dataclass
class DriveSample:
    statusword: int = 0
    position: int = 0          # counts
    velocity: int = 0          # rpm (brush)
    analog: tuple = (0,)       # mV
    stamp: float = -1.0        # SYNC count when received (-1: never)


class Epos2Drive:
    """One EPOS2 node: a ball screw (Position Mode after homing) or the brush (Profile Velocity Mode)."""

    def __init__(self, network, node_id: int, object_dictionary, layout: DriveLayout, drives, name: str = ""):
        self.network = network
        self.node_id = node_id
        self.layout = layout
        self.config = drives                   # hardware.config.DriveConfig
        self.name = name or f"epos2@{node_id}"
        self.node = network.add_node(node_id, object_dictionary)
        self.node.sdo.RESPONSE_TIMEOUT = drives.sdo_timeout
        self.node.sdo.MAX_RETRIES = 1   # one attempt (canopen counts down before testing: 0 would retry forever)
        self.tpdo_cob = layout.tpdo.cob_id(node_id)
        self.rpdo_cob = layout.rpdo.cob_id(node_id)
        self.sample = DriveSample()
        self.controlword = ds402.SHUTDOWN
        self.setpoint = 0
        self.enabled_by_master = False
        self.configured = False      # NMT operational with our mapping: only then does the stop send it PDOs
        self.emcy = []               # (code, description) received, latest last
        self.rebooted = False        # a boot-up frame came after configuration
        self.regulator_gains = {}
        self.last_heartbeat = 0      # SYNC count at the last heartbeat (at configuration until the first)
        self.sync_count = 0
        self.owed = 0                # TPDOs of past cycles still in flight: the next that arrive are late
        self.late_frames = 0
        self._lock = threading.Lock()
        self._fresh = threading.Event()
        self._arrived = threading.Event()      # any TPDO since arm(), this cycle's or a late one
        network.subscribe(self.tpdo_cob, self._on_tpdo)
        network.subscribe(0x700 + node_id, self._on_heartbeat)
        self.node.emcy.add_callback(self._on_emcy)

    # --- receive side (python-can notifier thread) ---------------------------------------------
    def _on_tpdo(self, can_id, data, timestamp):
        values = self.layout.tpdo.unpack(bytes(data))
        if values is None:
            return
        with self._lock:
            self._arrived.set()
            if self.owed > 0:          # an answer to an earlier SYNC that came after its wait: not this cycle's
                self.owed -= 1
                self.late_frames += 1
                return
            self.sample.statusword = values["statusword"]
            if "position" in values:
                self.sample.position = values["position"]
            if "velocity" in values:
                self.sample.velocity = values["velocity"]
            if "analog" in values:
                self.sample.analog = (values["analog"],)
            self.sample.stamp = self.sync_count
            self._fresh.set()

    def _on_heartbeat(self, can_id, data, timestamp):
        """A heartbeat carries the NMT state; 0x00 is a boot-up (the drive restarted, its
        configuration and reference lost), not a sign of life."""
        if data and data[0] & 0x7F == 0x00:
            if self.configured and not self.rebooted:
                log.error("%s (node %d) sent a boot-up frame: it restarted", self.name, self.node_id)
            self.rebooted = self.configured
            return
        self.last_heartbeat = self.sync_count

    def _on_emcy(self, entry):
        if entry.code:
            self.emcy.append((entry.code, ds402.describe_error(entry.code)))

    # --- SDO -------------------------------------------------------------------------------------
    def _where(self, index, sub):
        return f"{self.name} (node {self.node_id}): 0x{index:04X}/{sub or 0}"

    keepalive = staticmethod(lambda: None)     # the station's master heartbeat, kept going between transfers

    def sdo_write(self, index, sub, value):
        self.keepalive()
        try:
            var = self.node.sdo[index] if sub is None else self.node.sdo[index][sub]
            var.raw = value
        except Exception as err:  # canopen raises SdoCommunicationError / SdoAbortedError
            raise self._sdo_error(err)(f"{self._where(index, sub)}: SDO write failed: {err}") from err

    def sdo_read(self, index, sub=None):
        self.keepalive()
        try:
            return self.node.sdo[index].raw if sub is None else self.node.sdo[index][sub].raw
        except Exception as err:
            raise self._sdo_error(err)(f"{self._where(index, sub)}: SDO read failed: {err}") from err

    @staticmethod
    def _sdo_error(err):
        return DriveError if isinstance(err, SdoAbortedError) else DriveSilent

    def write_checked(self, index, sub, value, what: str = ""):
        """Write, read back, refuse on a mismatch."""
        self.sdo_write(index, sub, value)
        shown = self.sdo_read(index, sub)
        if shown != value:
            raise DriveError(f"{self._where(index, sub)}{' ' + what if what else ''} reads back {shown}, "
                             f"wrote {value}: refusing to start")

    # --- configuration ---------------------------------------------------------------------------
    def settings(self, encoder, max_nut_speed: float) -> list:
        """(index, sub, value, what) written at bring-up, in order (motor and sensor data apart:
        ``motor_data``)."""
        d = self.config
        rpm_per = encoder.rpm_per_metre_per_s
        motor_rpm_s = d.max_acceleration * rpm_per
        settings = [
            (0x1017, None, d.heartbeat_ms, "producer heartbeat"),
            (0x1016, 1, (d.master_node_id << 16) | d.consumer_heartbeat_ms, "consumer heartbeat of the master"),
            (0x100C, None, 0, "guard time (heartbeat is used)"), (0x100D, None, 0, "life time factor"),
            (0x6007, None, ABORT_CONNECTION_QUICK_STOP, "abort connection option"),
        ]
        if self.is_screw:
            h = d.homing
            limit = int(round(1.2 * max_nut_speed * rpm_per))
            settings += [(0x607F, None, min(limit, d.motor.max_speed_rpm), "max profile velocity"),
                         (0x60C5, None, int(round(motor_rpm_s)), "max acceleration"),
                         (0x6085, None, int(round(motor_rpm_s)), "quick-stop deceleration"),
                         (0x6065, None, encoder.to_counts(d.following_error), "max following error"),
                         (0x6098, None, h.method, "homing method"),
                         (0x6099, 1, int(round(h.speed * rpm_per)), "homing speed"),
                         (0x6099, 2, int(round(h.zero_speed * rpm_per)), "homing zero speed"),
                         (0x609A, None, int(round(h.acceleration * rpm_per)), "homing acceleration"),
                         (0x2080, None, h.current_threshold_ma, "homing current threshold"),
                         (0x607C, None, encoder.to_counts(h.offset), "home offset"),
                         (0x2081, None, encoder.to_counts(h.position), "home position")]
        else:
            full = d.motor.max_speed_rpm
            ramp = int(round(full / d.brush_ramp))
            settings += [(0x607F, None, full, "max profile velocity"), (0x6083, None, ramp, "profile acceleration"),
                         (0x6084, None, ramp, "profile deceleration"), (0x6085, None, 2 * ramp, "quick-stop deceleration")]
        return settings

    def motor_data(self) -> list:
        """(index, sub, wanted, what, bits) of the motor and sensor data, in the order they are
        written: motor type 0x6402 before its data 0x6410, the encoder 0x2210, and on a screw the
        home switch (0x2070 input function, 0x2071 mask and polarity). ``bits``: the bits of the
        object that are ours (``None``: all of it); the others keep what the drive holds."""
        d, m, h = self.config, self.config.motor, self.config.homing
        data = [(0x6402, None, m.type_code, f"motor type ({m.type})", None),
                (0x6410, 1, m.continuous_current_ma, "continuous current limit", None),
                (0x6410, 2, m.output_current_ma, "output current limit", None),
                (0x6410, 3, m.pole_pairs, "pole pairs", None), (0x6410, 4, m.max_speed_rpm, "max motor speed", None),
                (0x2210, 1, d.encoder_pulses, "encoder pulses", None),
                (0x2210, 2, 1, "encoder type (3 channels)", None),
                (0x2210, 4, int(h.encoder_polarity == "inverted"), f"encoder polarity ({h.encoder_polarity})", 0x1)]
        if self.is_screw and h.method in SWITCH_METHODS:
            data += [(0x2070, h.switch_input, HOME_SWITCH_FUNCTION, f"digital input {h.switch_input}: home switch", None),
                     (0x2071, 2, HOME_SWITCH_BIT, "home switch enabled in the input mask", HOME_SWITCH_BIT),
                     (0x2071, 3, HOME_SWITCH_BIT if h.switch_active == "low" else 0,
                      f"home switch polarity (active {h.switch_active})", HOME_SWITCH_BIT)]
        return data

    def commission(self):
        """Motor and sensor data: written and read back, or (``commissioned``) read and verified;
        the regulator gains always read and logged, and verified where ``bench.yaml`` gives them."""
        d = self.config
        for index, sub, wanted, what, bits in self.motor_data():
            held = self.sdo_read(index, sub)
            value = wanted if bits is None else (held & ~bits) | wanted
            if d.commissioned:
                if held != value:
                    raise DriveError(f"{self._where(index, sub)} {what}: the drive holds {held}, bench.yaml says "
                                     f"{value} (commissioned: true, so nothing is written); fix the drive in EPOS "
                                     "Studio or bench.yaml")
            elif held != value:
                self.write_checked(index, sub, value, what)
        gains = {}
        for name, (index, sub) in d.regulators.OBJECTS.items():
            gains[name] = self.sdo_read(index, sub)
            wanted = getattr(d.regulators, name)
            if wanted is not None and gains[name] != wanted:
                raise DriveError(f"{self._where(index, sub)} regulator {name.replace('_', ' ')} gain: the drive "
                                 f"holds {gains[name]}, bench.yaml says {wanted}; tune it in EPOS Studio or fix "
                                 "bench.yaml")
        self.regulator_gains = gains
        log.info("%s (node %d) regulators: %s", self.name, self.node_id,
                 ", ".join(f"{k} {v}" for k, v in gains.items()))

    @property
    def is_screw(self) -> bool:
        return self.layout.mode == POSITION_MODE

    def _map(self, pdo):
        """CiA 301's order: the PDO invalid (bit 31, the TPDO's no-RTR bit 30 kept), its mapping
        cleared, the entries, their count, transmission type and inhibit time, then valid again."""
        self.write_checked(pdo.comm_index, 1, pdo.cob_entry(self.node_id) | COB_INVALID, "(invalid while mapping)")
        self.write_checked(pdo.map_index, 0, 0)
        for k, field in enumerate(pdo.fields, start=1):
            self.write_checked(pdo.map_index, k, field.entry)
        self.write_checked(pdo.map_index, 0, len(pdo.fields))
        self.write_checked(pdo.comm_index, 2, pdo.transmission, "transmission type")
        if pdo.inhibit_100us is not None:
            self.write_checked(pdo.comm_index, 3, pdo.inhibit_100us, "inhibit time (100 us)")
        self.write_checked(pdo.comm_index, 1, pdo.cob_entry(self.node_id), "COB-ID")

    def disable_if_enabled(self):
        """A drive found powered (left so by EPOS Studio or another master) is disabled by SDO
        before anything is written: motor and sensor data are refused while it is."""
        state = ds402.decode(self.sdo_read(0x6041))
        if state in (ds402.State.OPERATION_ENABLED, ds402.State.SWITCHED_ON, ds402.State.READY_TO_SWITCH_ON,
                     ds402.State.QUICK_STOP_ACTIVE):
            log.warning("%s (node %d) was found in %s (left so by EPOS Studio or another master): disabled "
                        "before it is configured", self.name, self.node_id, state.value)
            self.sdo_write(0x6040, None, ds402.DISABLE_VOLTAGE)
            for _ in range(10):                      # the drive takes a moment to switch its power stage off
                shown = ds402.decode(self.sdo_read(0x6041))
                if shown == ds402.State.SWITCH_ON_DISABLED:
                    break
                time.sleep(0.01)
            else:
                raise DriveError(f"{self.name} (node {self.node_id}) was found in {state.value} and does not "
                                 f"disable (now {shown.value}): refusing to configure it")

    def configure(self, encoder, identity, max_nut_speed: float):
        """NMT pre-operational; identity; every setting written and read back; PDOs; NMT operational."""
        self.node.nmt.send_command(0x80)                # enter pre-operational
        vendor, product = self.sdo_read(0x1018, 1), self.sdo_read(0x1018, 2)
        if (vendor, product) != (identity.vendor_id, identity.product_code):
            raise DriveError(f"{self.name} (node {self.node_id}) is vendor 0x{vendor:08X} product 0x{product:08X}, "
                             f"not the EPOS2 70/10 of bench.yaml (0x{identity.vendor_id:08X} "
                             f"0x{identity.product_code:08X}): refusing to start")
        self.disable_if_enabled()
        self.commission()
        settings = self.settings(encoder, max_nut_speed)
        for index, sub, value, what in settings:
            self.write_checked(index, sub, value, what)
        self.set_mode(HOMING_MODE if self.is_screw else self.layout.mode)   # a screw ignores set-points until it jogs
        for direction, base in (("rpdo", 0x1400), ("tpdo", 0x1800)):   # invalidate every PDO we do not use
            used = getattr(self.layout, direction)
            for number in range(1, 5):
                if number != used.number:
                    cob = self.sdo_read(base + number - 1, 1)
                    if not cob & COB_INVALID:
                        self.write_checked(base + number - 1, 1, cob | COB_INVALID, "(unused PDO invalidated)")
        self._map(self.layout.rpdo)
        self._map(self.layout.tpdo)
        self.node.nmt.send_command(0x01)                # start (operational)
        self.configured = True
        self.last_heartbeat = self.sync_count           # the timeout runs from here
        log.info("%s (node %d) configured: %d settings read back", self.name, self.node_id,
                 len(settings))

    def set_mode(self, mode: int):
        self.sdo_write(0x6060, None, mode)
        shown = self.sdo_read(0x6061)
        if shown != mode:
            raise DriveError(f"{self.name}: mode of operation reads back {shown}, wanted {mode}")

    # --- cyclic ------------------------------------------------------------------------------------
    def send_rpdo(self):
        self.network.send_message(self.rpdo_cob, self.layout.rpdo.pack(controlword=self.controlword & 0xFFFF,
                                                                       setpoint=int(self.setpoint)))

    def arm(self, sync_count: int):
        """Called just before SYNC: the next TPDO belongs to this cycle."""
        with self._lock:
            self.sync_count = sync_count
            self._fresh.clear()
            self._arrived.clear()

    def wait_arrival(self, timeout: float) -> bool:
        return self._arrived.wait(timeout)

    def wait_fresh(self, timeout: float) -> bool:
        if self._fresh.wait(timeout):
            return True
        with self._lock:                # too late for this cycle: when it comes, it is not the next one's
            if not self._fresh.is_set():
                self.owed += 1
                return False
        return True

    @property
    def state(self) -> ds402.State:
        return ds402.decode(self.sample.statusword)

    def enable_step(self) -> bool:
        """One step of the CiA 402 ladder toward OPERATION ENABLED, at bring-up only; True when there.

        A drive in FAULT or QUICK STOP ACTIVE is not walked back: that takes an operator
        (``reset_faults``)."""
        state = self.state
        if state in (ds402.State.FAULT, ds402.State.FAULT_REACTION_ACTIVE, ds402.State.QUICK_STOP_ACTIVE):
            code = f" (last error: {self.emcy[-1][1]})" if self.emcy else ""
            raise DriveError(f"{self.name} (node {self.node_id}) is in {state.value}{code}: it is not re-enabled "
                             "automatically; clear it with `ropeclean bench --reset-faults` once the cause is fixed")
        if state == ds402.State.OPERATION_ENABLED:
            self.enabled_by_master = True
            self.controlword = ds402.ENABLE_OPERATION
            return True
        self.controlword = {ds402.State.SWITCH_ON_DISABLED: ds402.SHUTDOWN,
                            ds402.State.READY_TO_SWITCH_ON: ds402.SWITCH_ON,
                            ds402.State.SWITCHED_ON: ds402.ENABLE_OPERATION}.get(state, ds402.SHUTDOWN)
        return False

    def hold_controlword(self) -> bool:
        """Every cycle: True while the drive runs as enabled. A drive that left OPERATION ENABLED on
        its own (quick stop, fault, disabled) gets QUICK STOP from now on, never ENABLE OPERATION."""
        if self.enabled_by_master and self.state == ds402.State.OPERATION_ENABLED:
            self.controlword = self.controlword if self.controlword == ds402.START_HOMING else ds402.ENABLE_OPERATION
            return True
        if self.enabled_by_master:
            log.warning("%s (node %d) left operation enabled (%s): held in quick stop", self.name, self.node_id,
                        self.state.value)
        self.enabled_by_master = False
        self.controlword = ds402.QUICK_STOP
        return False

    def heartbeat_age(self, period: float) -> float:
        """Seconds of bench time since the last heartbeat, or since configuration before the first."""
        return (self.sync_count - self.last_heartbeat) * period


def reset_faults(bench, network) -> list[str]:
    """The operator's action after a fault or a quick stop: controlword 0x00, the fault-reset edge
    0x80, 0x00 by SDO to each drive; returns each drive's state after it."""
    od = import_od(str(bench.resolve(bench.drives.object_dictionary)))
    out = []
    for node_id in (*bench.drives.screw_nodes, bench.drives.brush_node):
        node = network.add_node(node_id, od)
        node.sdo.RESPONSE_TIMEOUT = bench.drives.sdo_timeout
        for word in (ds402.DISABLE_VOLTAGE, ds402.FAULT_RESET, ds402.DISABLE_VOLTAGE):
            node.sdo[0x6040].raw = word
        out.append(f"node {node_id}: {ds402.decode(node.sdo[0x6041].raw).value}")
    return out
