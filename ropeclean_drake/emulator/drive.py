"""One emulated EPOS2 70/10 for the adversarial emulated bench (``emulator``): a canopen ``LocalNode``
built from an EDS that decodes RPDOs and encodes TPDOs by the mapping written into its dictionary,
evaluates a changed controlword by CiA 402's transitions, watches the master's heartbeat on the
bench's clock (0x1016, 0x6007), homes on its home switch (the input function, mask and polarity
written into 0x2070/0x2071), and runs its servo demand within the speed, acceleration,
software-limit and following-error limits of its dictionary.

Its SDO server refuses what a real drive refuses (``sdo_rules``); its homing is ``homing``."""

from __future__ import annotations

from canopen.objectdictionary import ODVariable

from ..hardware import ds402
from ..hardware.pdo import (
    COB_INVALID,
    HOMING_MODE,
    POSITION_MODE,
    PROFILE_VELOCITY_MODE,
)

from . import homing
from .homing import HOME_SWITCH_BIT
from .sdo_rules import refuse


class EmulatedDrive:
    """One EPOS2 70/10 as its EDS and firmware describe it (see the module doc)."""

    def __init__(self, bench, node_id, od_path, role):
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
        self.homings = 0               # homings completed (each start edge begins one)
        self.stale_status, self.stale_until = 0, -1    # the last homing's bits, shown for one SYNC after an edge
        self.homing_dir = 1.0
        self.last_async_at = {}
        self._internal = False
        self.local.add_write_callback(self.write_rule)
        self.local.add_write_callback(self._on_sdo_write)
        self.local.add_read_callback(self._on_sdo_read)

    # --- object dictionary ------------------------------------------------------------------------
    def _var(self, index, sub):
        obj = self.local.object_dictionary[index]
        return obj if isinstance(obj, self._variable) else obj[sub]

    LIVE = (0x6041, 0x6064, 0x606C, 0x207C, 0x2071)     # read from the drive's state, not stored

    def get(self, index, sub=0) -> int:
        key = (index, sub)
        if key in self._memo:
            return self._memo[key]
        if index in self.LIVE and not (index == 0x2071 and sub != 1):
            return self.tpdo_values(index, sub)
        return self.get_stored(index, sub)

    def get_stored(self, index, sub=0) -> int:
        key = (index, sub)
        try:
            var = self._var(index, sub)
            raw = self.local.get_data(index, sub, check_readable=False)
        except (KeyError, Exception):  # noqa: BLE001 - not in this EDS, or no value: reads as 0
            return 0
        value = self._memo[key] = var.decode_raw(raw) if raw else 0
        return value

    def _on_sdo_read(self, index, subindex, od):
        if index == 0x2071 and subindex != 1:
            return None
        return self.tpdo_values(index, subindex) if index in self.LIVE else None

    def put(self, index, sub, value):
        """The drive's own write (no SDO rule applies)."""
        var = self._var(index, sub)
        self._memo.pop((index, sub), None)
        self._internal = True
        try:
            self.local.set_data(index, sub, var.encode_raw(int(value)), check_writable=False)
        finally:
            self._internal = False

    def write_rule(self, index, subindex, od, data):
        """An SDO download a real EPOS2 refuses raises its abort code (``sdo_rules.refuse``)."""
        if not self._internal:
            refuse(self, index, subindex, od.decode_raw(data), od)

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
        """A controlword is a command when it changes (the same word again is no new command).
        In Homing Mode every rising edge of bit 4 starts a new homing; the last one's attained bit
        still shows in the statusword of that SYNC."""
        edge = bool(controlword & 0x80) and not (self.previous_controlword & 0x80)
        start_edge = bool(controlword & 0x10) and not (self.previous_controlword & 0x10)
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
        if self.state == ds402.State.OPERATION_ENABLED and self.mode == HOMING_MODE and start_edge:
            self.stale_status, self.stale_until = self.homing_status, self.bench.sync_count + 1
            self.homing, self.homing_status = "start", 0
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
            word |= self.stale_status if self.bench.sync_count < self.stale_until else self.homing_status
        return word

    @property
    def encoder_sign(self) -> int:
        """-1 when the encoder counts against the motor (its wiring against 0x2210/4 bit 0)."""
        inverted = self.node_id in self.bench.faults.encoder_inverted
        return -1 if inverted != bool(self.get(0x2210, 4) & 1) else 1

    def home_switch_active(self) -> bool:
        return homing.switch_active(self)

    def tpdo_values(self, index, sub):
        b = self.bench
        i = b.screw_index(self)
        if index == 0x6041:
            return self.statusword
        if index == 0x2071:
            return (HOME_SWITCH_BIT if self.home_switch_active() else 0) if sub == 1 else self.get_stored(index, sub)
        if index == 0x6064:
            return self.encoder_sign * b.encoder.to_counts(b.q[i]) + self.offset_counts if i is not None else 0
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
            if not (sync and 1 <= kind <= 240) and not (not sync and kind >= 254):
                continue                     # not this TPDO's turn: nothing to pack (every tick runs this)
            inhibit = self.get(0x1800 + n, 3) * 100e-6 if not sync else 0.0
            if not sync and self.bench.now - self.last_async_at.get(n, -1.0) < inhibit - 1e-9:
                continue                     # within its inhibit time: nothing to pack either
            payload = b"".join(self._var(index, sub).encode_raw(int(self.tpdo_values(index, sub)))
                               for index, sub, _ in self._mapping(0x1A00 + n))
            if sync and 1 <= kind <= 240:
                count = self.sync_counter.get(n, 0) + 1
                self.sync_counter[n] = count
                if count % kind == 0:
                    out.append((cob_entry & 0x7FF, payload))
            elif not sync and kind >= 254 and self.last_async.get(n) != payload:
                self.last_async[n], self.last_async_at[n] = payload, self.bench.now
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
            target = homing.target(self, q)
            if target is None:
                return
            vmax = min(vmax, self.get(0x6099, 1) / rpm if self.homing == "search" else self.get(0x6099, 2) / rpm)
        elif self.mode == POSITION_MODE:
            counts = self.get(0x2062)
            lo, hi = self.get(0x607D, 1), self.get(0x607D, 2)
            if not lo <= counts <= hi:
                self.fault(0xFF09)
                return
            if self.encoder_sign > 0:
                target = b.encoder.to_metres(counts - self.offset_counts)
            else:       # the encoder counts against the motor: the servo turns the nut the wrong way
                behind = b.encoder.to_metres(counts - self.tpdo_values(0x6064, 0))
                if abs(behind) > b.encoder.to_metres(self.get(0x6065) or 2000):
                    self.fault(0x8611)
                    return
                target = q + behind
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
        if abs(self.demand - q) > window:          # homing too: a nut pushed into its end stop faults here
            self.fault(0x8611)

    def _referenced(self, q):
        homing.referenced(self, q)

    def reboot(self):
        """Power cycle or NMT reset: the dictionary back to the EDS defaults, the state machine and
        the reference lost, NMT pre-operational, a boot-up frame (0x700 + id, state 0x00)."""
        self.local.data_store.clear()
        self._memo.clear()
        info = self.local.object_dictionary.device_information
        self.put(0x1018, 1, info.vendor_number or 0)
        self.put(0x1018, 2, info.product_number or 0)
        self.put(0x1018, 4, self.bench.serial(self.node_id))
        self.state, self.previous_controlword, self.pending = ds402.State.SWITCH_ON_DISABLED, 0, []
        self.referenced, self.homing, self.homing_status, self.demand = False, None, 0, None
        self.master_seen = self.master_lost_at = None
        i = self.bench.screw_index(self)
        self.offset_counts = -self.bench.encoder.to_counts(self.bench.q[i]) if i is not None else 0
        self.local.nmt.state = "PRE-OPERATIONAL"
        self.bench.send(0x700 + self.node_id, bytes([0x00]))
