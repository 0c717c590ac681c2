"""Day one on a real EPOS2 bench, against the stricter emulator (its SDO server refuses what a drive
refuses; home switch on an input with a polarity; end stops; re-homing on every start edge; boot-up
frames; an adapter with several transmit mailboxes): the motor data, the homing, the PDO values,
the nodes' identity, the start state, the heartbeat's state byte and the SYNC/RPDO order."""

import dataclasses

import numpy as np
import pytest

from ropeclean_drake.config import ConfigError
from ropeclean_drake.emulator.bench import EmulatedBench
from ropeclean_drake.hardware import ds402
from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.hardware.epos2 import DriveError
from ropeclean_drake.hardware.station import build_hardware_station
from ropeclean_drake.station import Status, StationConfig
from ropeclean_drake.station.config import HardwareStationConfig

BENCH = BenchConfig.load("hardware/bench.yaml")
CONFIG = StationConfig(kind="hardware", hardware=HardwareStationConfig(emulate=True, emulated_clock="sync"))


def with_drives(bench=BENCH, **changes):
    return dataclasses.replace(bench, drives=dataclasses.replace(bench.drives, **changes))


def with_homing(**changes):
    return with_drives(homing=dataclasses.replace(BENCH.drives.homing, **changes))


class Bench:
    """An emulated bench (lock-step) and the hardware stations brought up on it, one after another."""

    def __init__(self, bench=BENCH, faults=None, **emulator):
        self.bench = bench
        self.emulator = EmulatedBench(bench, CONFIG, **emulator)
        if faults:
            self.emulator.inject(**faults)
        self.writes = []                     # every SDO download the drives took: (node, index, sub, value)
        for node, drive in self.emulator.drives.items():
            rule = drive.write_rule

            def record(index, subindex, od, data, node=node, rule=rule, drive=drive):
                if not drive._internal:
                    self.writes.append((node, index, subindex, od.decode_raw(data)))
                rule(index, subindex, od, data)
            drive.local._write_callbacks[drive.local._write_callbacks.index(drive.write_rule)] = record
        self.io = None

    def up(self):
        """A station brought up; its ``CanIo``."""
        network = self.emulator.connect_master()
        try:
            station = build_hardware_station(CONFIG, self.bench, network=network, peer=self.emulator)
        except BaseException:
            self.emulator.close()
            raise
        self.io = station.GetSubsystemByName("can_io")
        return self.io

    def down(self):
        """The orderly stop, the master's bus released (the drives keep power)."""
        self.io.stop()
        self.io.network.disconnect()

    def close(self):
        if self.io is not None:
            self.io.network.disconnect()
        self.emulator.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@pytest.fixture(scope="module")
def standard():
    """The packaged bench brought up once, for the tests that only read what bring-up left."""
    with Bench() as b:
        b.up()
        yield b


def refused(match, **kwargs):
    """Bring-up on a bench with ``kwargs`` fails with ``match``; the emulator of that bench."""
    bench = Bench(**kwargs)
    with pytest.raises(DriveError, match=match):
        bench.up()
    return bench.emulator


# --- item 1: motor type and data, commissioned drives, regulator gains -----------------------------------
def test_motor_type_is_written_before_the_motor_data_and_the_regulators_are_read(standard):
    b = standard
    for node, drive in b.emulator.drives.items():
        assert drive.get(0x6402) == 1, node            # brushed DC, not the drive's default 10 (EC)
        order = [(i, s) for n, i, s, _ in b.writes if n == node]
        assert order.index((0x6402, 0)) < order.index((0x6410, 1)), node
        assert drive.get(0x6410, 2) == BENCH.drives.motor.output_current_ma
    gains = b.io.screws[0].regulator_gains                  # the EDS defaults the drive holds, read and kept
    assert (gains["current_p"], gains["velocity_p"], gains["position_p"], gains["position_d"]) == (300, 1000, 150, 200)


def test_a_commissioned_drive_is_verified_not_written():
    emulator = refused(r"0x6402.*motor type \(brushed_dc\): the drive holds 10.*commissioned",
                       bench=with_drives(commissioned=True))
    assert emulator.drives[1].get(0x6402) == 10
    with Bench(bench=with_drives(regulators=dataclasses.replace(BENCH.drives.regulators, position_p=151))) as b:
        with pytest.raises(DriveError, match="0x60FB/1 regulator position p gain: the drive holds 150"):
            b.up()


def test_the_force_the_current_limit_implies_must_fit_the_load_cells():
    motor = dataclasses.replace(BENCH.drives.motor, output_current_ma=11540)
    with pytest.raises(ConfigError, match=r"push 946 N at the nut.*196 N.*at most 2391 mA"):
        with_drives(motor=motor).__post_init__()
    with pytest.raises(ConfigError, match="current_threshold_ma = 2500 exceeds the output current limit"):
        with_homing(current_threshold_ma=2500)


# --- item 2: the home switch, the jog, the travel limit ------------------------------------------------------
def test_homing_sets_the_switch_input_and_polarity_and_jogs_away_first(standard):
    b = standard
    screw = b.emulator.drives[1]
    assert screw.get(0x2070, 4) == 2                       # input 4: the home switch
    assert screw.get(0x2071, 2) & 0x4 and not screw.get(0x2071, 3) & 0x4   # enabled, active high
    assert screw.get(0x2210, 4) & 0x1 == 0
    assert screw.homings == 1 and not any(b.emulator.end_stop_hit)


@pytest.mark.parametrize("fault, match", [
    (dict(home_switch_broken=True), r"screw 1 \(node 1\): homing searched 8\d mm .*without the home switch tripping"),
    (dict(home_switch_inverted=True), r"home switch .* reads active 20 mm away from it: its polarity is inverted"),
    (dict(encoder_inverted={1}), r"screw 1 \(node 1\): told to jog -20.0 mm, its encoder moved \+"),
])
def test_a_switch_that_never_trips_or_reads_inverted_stops_before_the_end_stop(fault, match):
    emulator = refused(match, faults=fault)
    assert not any(emulator.end_stop_hit)
    stop = emulator.stops[0][1]
    assert np.all(emulator.q_max < stop - 0.02)            # 20 mm short of the end stop at least
    off = (ds402.State.SWITCH_ON_DISABLED, ds402.State.FAULT)     # power stage off (a runaway faults first)
    assert all(d.state in off for d in emulator.drives.values())


def test_a_switch_wired_to_another_input_never_trips_and_stops_the_search():
    emulator = refused("without the home switch tripping", switch_input=3)
    assert not any(emulator.end_stop_hit)


def test_the_travel_limit_must_stop_short_of_the_end_stop():
    with pytest.raises(ConfigError, match="into the end stop"):
        with_homing(max_travel=0.09)


# --- item 3: a second bring-up homes again ----------------------------------------------------------------------
def test_two_bring_ups_without_a_power_cycle_home_twice_and_reach_the_switch():
    with Bench() as b:
        b.up()
        b.down()
        b.emulator.q_max = b.emulator.q.copy()
        io = b.up()
        screws = [b.emulator.drives[n] for n in BENCH.drives.screw_nodes]
        assert [s.homings for s in screws] == [2, 2]
        assert np.all(b.emulator.q_max >= b.emulator.home_switch)          # the nuts went to the switch again
        assert all(s.mode == -1 and s.enabled for s in screws)
        measured = np.array([io.encoder.to_metres(s.sample.position) for s in io.screws])
        assert np.allclose(measured, b.emulator.q, atol=5e-4)


# --- item 4: PDO values a drive accepts -------------------------------------------------------------------------
def test_every_tpdo_cob_id_write_keeps_bit_30_and_transmission_types_are_1_or_255(standard):
    b = standard
    cob_writes = [(n, i, v) for n, i, s, v in b.writes if 0x1800 <= i <= 0x1803 and s == 1]
    assert cob_writes and all(v & 0x40000000 for _, _, v in cob_writes)
    kinds = {v for n, i, s, v in b.writes if (0x1400 <= i <= 0x1403 or 0x1800 <= i <= 0x1803) and s == 2}
    assert kinds <= {1, 255}
    brush = b.emulator.drives[BENCH.drives.brush_node]
    assert brush.get(0x1800, 2) == 255 and brush.get(0x1800, 3) == 100      # on change, 10 ms apart at most


@pytest.mark.parametrize("index, sub, value, code", [
    (0x1800, 1, 0x40000185, "0x08000022"),     # a PDO parameter while operational
    (0x1A00, 0, 0, "0x08000022"),
    (0x6060, None, 4, "0x06090030"),           # a mode the EPOS2 does not have
    (0x6098, None, 20, "0x06090030"),          # nor this homing method
    (0x6410, 1, 1000, "0x08000022"),           # motor data with the power stage on
    (0x2210, 1, 8, "0x06090030"),              # below the EDS's low limit of 16 pulses
])
def test_the_emulated_drive_refuses_what_a_drive_refuses(standard, index, sub, value, code):
    with pytest.raises(DriveError, match=f"SDO write failed: Code {code}"):
        standard.io.screws[0].sdo_write(index, sub, value)


# --- item 5: node identity --------------------------------------------------------------------------------------
def test_swapped_node_switches_are_refused_naming_both_serials():
    serials = {1: 0x1111, 2: 0x2222, 3: 0x3333}
    bench = with_drives(serial_numbers=serials)
    refused(r"swapped: node 1 has serial 0x00002222, which bench.yaml gives to node 2.*"
            r"node 2 has serial 0x00001111, which bench.yaml gives to node 1",
            bench=bench, serials={1: 0x2222, 2: 0x1111, 3: 0x3333})
    with Bench(bench=bench, serials=serials) as b:
        b.up()


# --- item 6: a drive found enabled ----------------------------------------------------------------------------
def test_a_drive_found_enabled_is_disabled_before_it_is_configured(caplog):
    with Bench(start_enabled={1, 2, 3}) as b:
        b.up()
        assert "found in operation enabled" in caplog.text
        assert all(d.enabled for d in b.emulator.drives.values())
        assert b.emulator.drives[1].get(0x6402) == 1


# --- item 9: boot-up is not a heartbeat; set-points act one SYNC later, whatever the adapter --------------------
def test_a_boot_up_frame_is_not_a_heartbeat_and_flags_the_restart():
    with Bench() as b:
        io = b.up()
        for _ in range(5):
            io.exchange(io.last_setpoint, 0)
        beat = io.screws[0].last_heartbeat
        b.emulator.inject(reboot_node=1)
        for _ in range(3):
            io.exchange(io.last_setpoint, 0)
        assert io.screws[0].rebooted and io.screws[0].last_heartbeat == beat
        status = io._read(fresh=True)[-1]
        assert status & Status.COMMUNICATION
        assert "screw 1 (node 1) restarted" in io.fault_report()


def set_point_delay(io, drive) -> tuple:
    """0x2062 of ``drive`` after the cycle that sends a new set-point and after the next one."""
    new = [c + 50 for c in io.last_setpoint]
    old = io.last_setpoint[0]
    io.exchange(new, 0)
    first = drive.get(0x2062)
    io.exchange(new, 0)
    io.last_setpoint = new
    return first - old, drive.get(0x2062) - old


def test_a_set_point_acts_one_sync_after_the_sync_it_follows(standard):
    """The same on an adapter that sends frames queued together by priority (SYNC first). The
    adapter batches frames queued within 0.5 ms of wall time (``emulator.adapter.MailboxAdapter``):
    on a loaded host its timer thread can fire a cycle late, and that cycle's frames go out after
    the next SYNC, or go out before their own SYNC; so the case is measured over a few cycles and
    must show in at least one."""
    assert set_point_delay(standard.io, standard.emulator.drives[1]) == (0, 50)
    with Bench(adapter_mailboxes=3) as b:
        io = b.up()
        seen = [set_point_delay(io, b.emulator.drives[1]) for _ in range(5)]
        assert (0, 50) in seen, seen
