"""A bench a real EPOS2 70/10 would accept, against the adversarial emulator: drives built
from the EDS (the maker's defaults: four RxPDOs valid, TxPDO1 asynchronous), PDOs decoded by the
mapping written, the controlword evaluated when written, its own clock for heartbeats, an
un-referenced encoder, following error and limits. One test (or a few) per item 1-7 of the issue."""

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from ropeclean_drake.config import ConfigError
from ropeclean_drake.hardware import ds402
from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.hardware.epos2 import DriveError
from ropeclean_drake.hardware.host_timing import HostTooSlow
from ropeclean_drake.hardware.pdo import RPDO_BASE, bus_budget, frame_bits, legacy_budget_bits
from ropeclean_drake.realtime.runner import read_log, run_bench
from ropeclean_drake.station import Status, StationConfig, make_station
from ropeclean_drake.station.config import HardwareStationConfig

REPO = Path(__file__).resolve().parent.parent
VENDOR_EDS = REPO.parent / "shared" / "reference" / "epos2_70_10_vendor.eds"
BENCH = BenchConfig.load("hardware/bench.yaml")
T = BENCH.period


def bring_up(clock="sync", bench=None, before=None):
    """A hardware station on an emulated bench, brought up; (station, can_io, emulator)."""
    from ropeclean_drake.emulator import bench as emulator_module
    original = emulator_module.EmulatedBench.__init__

    def patched(self, *args, **kwargs):
        original(self, *args, **kwargs)
        if before is not None:
            before(self)
    emulator_module.EmulatedBench.__init__ = patched
    try:
        path = None
        if bench is not None:
            import tempfile

            import yaml

            from ropeclean_drake.config import to_dict
            path = Path(tempfile.mkstemp(suffix=".yaml")[1])
            path.write_text(yaml.safe_dump(to_dict(bench)))
        try:
            station = make_station(StationConfig(kind="hardware", hardware=HardwareStationConfig(
                emulate=True, emulated_clock=clock, bench=str(path) if path else None)))
        except HostTooSlow as err:       # measured at bring-up on the wall clock: not the test's subject
            pytest.skip(str(err).split(";")[0])
    finally:
        emulator_module.EmulatedBench.__init__ = original
    io = station.GetSubsystemByName("can_io")
    return station, io, io.peer


def close(io):
    io.peer.close()
    io.network.disconnect()


def cycle(io, n=1):
    for _ in range(n):
        io.exchange(io.last_setpoint, 0)


def run_with(tmp_path, hook, duration=1.0, **kwargs):
    seen = {}

    def on_cycle(t, io):
        seen["io"] = io
        hook(t, io)
    result = run_bench(scenario="sim_sine_0.1hz_30mm", mode="ftic+dob", duration=duration,
                       log_path=tmp_path / "log.csv", on_cycle=on_cycle, realtime=kwargs.pop("realtime", False))
    return result, seen["io"], read_log(result.log)


# --- item 1: no frame of ours lands on a drive as a command ----------------------------------------
def test_sensor_frames_use_cob_ids_no_drive_listens_to():
    import canopen
    import cantools
    dbc = cantools.database.load_file(str(REPO / "hardware" / "sensors.dbc"))
    listened = set()
    for node in (*BENCH.drives.screw_nodes, BENCH.drives.brush_node):
        od = canopen.import_od(str(REPO / "hardware" / "epos2_70_10.eds"), node_id=node)
        listened |= {od[0x1400 + n][1].default & 0x7FF for n in range(4)}   # the maker's defaults: all valid
    assert 0x301 in listened                     # where the IR frame used to go
    assert not {m.frame_id for m in dbc.messages} & listened


def test_unused_pdos_are_invalidated_and_a_foreign_frame_is_ignored():
    station, io, emulator = bring_up()
    try:
        for node, drive in emulator.drives.items():
            for n in (1, 2, 3):                  # RPDO2-4, TPDO2-4
                assert drive.get(0x1400 + n, 1) & 0x80000000, (node, "rpdo", n + 1)
                assert drive.get(0x1800 + n, 1) & 0x80000000, (node, "tpdo", n + 1)
        before = emulator.drives[1].state
        # an IR frame on drive 1's default RxPDO2 COB-ID (1029 mV = 0x0405, disable voltage, when taken)
        emulator.network.send_message(RPDO_BASE[1] + 1, bytes([0x05, 0x04, 0xE8, 0x03] * 2))
        io.network.send_message(RPDO_BASE[1] + 1, bytes([0x05, 0x04, 0xE8, 0x03] * 2))
        cycle(io, 5)
        assert emulator.drives[1].state == before == ds402.State.OPERATION_ENABLED
        assert emulator.drives[1].mode == -1
        assert not any(drive.emcy for drive in io.drives)
    finally:
        close(io)


# --- item 2: the drives watch the master -------------------------------------------------------------
def test_bring_up_arms_the_drives_watch_on_the_master():
    station, io, emulator = bring_up()
    try:
        d = BENCH.drives
        for node, drive in emulator.drives.items():
            assert drive.get(0x1016, 1) == (d.master_node_id << 16) | d.consumer_heartbeat_ms, node
            assert drive.get(0x6007) == 3                              # abort connection: quick stop
            assert (drive.get(0x100C), drive.get(0x100D)) == (0, 0)    # node guarding off
            assert drive.master_seen is not None                       # the master's heartbeat arrives
    finally:
        close(io)


@pytest.mark.realtime
def test_master_loss_quick_stops_every_drive_by_itself():
    """Its heartbeat and PDOs stop at once, as when its process is killed: each drive quick-stops on
    its own clock within the consumer time plus one cycle (wall clock, bus modelled)."""
    station, io, emulator = bring_up(clock="wall")
    try:
        for _ in range(int(0.3 / T)):                                 # the brush spinning up
            io.exchange(io.last_setpoint, 3000)
            time.sleep(max(0.0, T - 0.001))
        assert all(drive.enabled for drive in emulator.drives.values())
        io.network.bus.send = lambda *args, **kwargs: None            # the master is gone
        io._heart_stop = True
        time.sleep(0.3)
        limit = BENCH.drives.consumer_heartbeat_ms * 1e-3 + T
        for node, drive in emulator.drives.items():
            assert drive.state == ds402.State.QUICK_STOP_ACTIVE, (node, drive.state)
            assert drive.quick_stop_at - emulator.last_master_frame <= limit + 1e-6, node
        brush = emulator.drives[BENCH.drives.brush_node]
        time.sleep(0.2)
        assert abs(brush.velocity) < 1.0                                # ramped down by 0x6085
    finally:
        close(io)


# --- item 3: the stop disables ---------------------------------------------------------------------
def test_stop_is_quick_stop_then_disable_confirmed(tmp_path):
    result, io, data = run_with(tmp_path, lambda t, io: None, duration=0.3)
    assert result.stopped_by == "end"
    assert "quick stop then disable confirmed by every drive" in io.stop_report
    for node, drive in io.peer.drives.items():
        assert drive.state == ds402.State.SWITCH_ON_DISABLED, node
        assert drive.get(0x1016, 1) == 0, node        # the drives no longer expect the master


# --- item 4: no automatic re-enable ---------------------------------------------------------------------
def test_a_drive_that_quick_stopped_is_not_walked_back(tmp_path):
    states = []

    def hook(t, io):
        if abs(t - 0.3) < 1e-9:
            io.peer.inject(quick_stop_node=1)
        if t > 0.3:
            states.append(io.peer.drives[1].state)
    result, io, data = run_with(tmp_path, hook)
    assert ds402.State.OPERATION_ENABLED not in states
    status = data["station_status"].astype(int)
    assert np.any(status & Status.DRIVE_FAULT) and result.stopped_by.startswith("fault")
    assert "screw 1 (node 1) quick stop active, statusword 0x0007" in result.stopped_by   # which drive, its word


def test_a_drive_in_fault_at_bring_up_is_refused_and_reset_by_the_operator():
    from ropeclean_drake.hardware.epos2 import reset_faults

    def faulted(emulator):
        emulator.drives[2].fault(0x8611)
    with pytest.raises(DriveError, match="reset-faults"):
        bring_up(before=faulted)
    from ropeclean_drake.emulator.bench import EmulatedBench
    emulator = EmulatedBench(BENCH)
    emulator.drives[2].fault(0x8611)
    network = emulator.connect_master()
    try:
        states = reset_faults(BENCH, network)
        assert emulator.drives[2].state == ds402.State.SWITCH_ON_DISABLED
        assert "node 2: switch on disabled" in states
    finally:
        network.disconnect()
        emulator.close()


# --- item 5: homing ----------------------------------------------------------------------------------------
def test_positions_are_referenced_by_homing_before_use():
    station, io, emulator = bring_up()
    try:
        assert all(emulator.drives[n].referenced for n in BENCH.drives.screw_nodes)
        measured = station.GetOutputPort("ball_screw.position_measured").Eval(station.CreateDefaultContext())
        assert np.allclose(measured, emulator.q, atol=5e-4)        # the true nut positions, not counts from 0
        assert np.allclose(measured, io.initial_position, atol=2e-3)
        lo = io.encoder.to_counts(0.3165)
        assert all(abs(emulator.drives[n].get(0x607D, 1) - lo) < 100 for n in BENCH.drives.screw_nodes)
    finally:
        close(io)


def test_the_emulated_encoder_reads_zero_at_power_up():
    from ropeclean_drake.emulator.bench import EmulatedBench
    emulator = EmulatedBench(BENCH)
    try:
        assert emulator.drives[1].tpdo_values(0x6064, 0) == 0 and emulator.q[0] > 0.4
    finally:
        emulator.close()


# --- item 6: timing -------------------------------------------------------------------------------------
@pytest.mark.realtime
def test_a_late_tpdo_is_not_taken_for_the_next_cycles():
    """TPDOs 1.2 periods late: each comes after its wait; taken as the next cycle's answer it would hide
    the delay. The station discards it and flags the samples stale."""
    station, io, emulator = bring_up(clock="wall")
    try:
        emulator.inject(tpdo_late=1.2 * T)
        fresh = [io.exchange(io.last_setpoint, 0) for _ in range(100)]
        assert sum(fresh) < 10, sum(fresh)
        assert min(d.late_frames for d in io.screws) > 50
    finally:
        close(io)


@pytest.mark.realtime
def test_the_tpdo_wait_covers_the_modelled_bus():
    """The round trip takes at least the bits the bus must carry (bandwidth modelled), and the wait covers it."""
    station, io, emulator = bring_up(clock="wall")
    try:
        fresh, took, starts = [], [], []
        for _ in range(250):
            start = time.perf_counter()
            starts.append(start)
            fresh.append(io.exchange(io.last_setpoint, 0))
            took.append(time.perf_counter() - start)
            time.sleep(max(0.0, T - (time.perf_counter() - start)))
        # A wait shorter than the modelled bus would leave every cycle stale. Cycles this test started
        # late say nothing of the wait; the rest still lose a few to the emulator's thread sharing this
        # process's interpreter lock on a loaded machine (0.95-0.96 fresh in full runs on 2 shared cores).
        on_time = np.r_[True, np.diff(starts) < 1.5 * T]
        if on_time.mean() < 0.95:   # measured: 0.64 with two Monte-Carlo workers on the 2 cores; at 0.90, 0.86 fresh
            pytest.skip(f"the machine is too loaded to judge a real-time wait: only {on_time.mean():.0%} of "
                        "this test's own cycles started on time")
        assert np.mean(np.asarray(fresh)[on_time]) > 0.9, (np.mean(fresh), on_time.mean())
        carried = (2 * frame_bits(6) + frame_bits(0) + 2 * frame_bits(8)) / BENCH.bitrate   # RPDOs, SYNC, TPDOs
        assert np.median(took) > carried, (np.median(took), carried)
    finally:
        close(io)


@pytest.mark.slow
def test_one_error_frame_is_not_a_fault_but_a_burst_and_bus_off_are(tmp_path):
    for change, expect in ((dict(error_frames=1), False), (dict(error_frames=20), True), (dict(bus_off=True), True)):
        def hook(t, io, change=change):
            if abs(t - 0.3) < 1e-9:
                io.peer.inject(**change)
        result, io, data = run_with(tmp_path, hook, duration=0.6)
        flagged = np.any(data["station_status"].astype(int) & Status.COMMUNICATION)
        assert flagged == expect, change
        assert result.stopped_by.startswith("fault") == expect, change


# --- item 7: the smaller ones ---------------------------------------------------------------------------
def test_error_codes_of_the_epos2():
    assert ds402.describe_error(0xFF06) == "negative limit switch"
    assert ds402.describe_error(0xFF07) == "positive limit switch"
    assert ds402.describe_error(0x8210) == "PDO not processed due to length error"


@pytest.mark.parametrize("bias, flag", [(-5000.0, True), (4900.0, True), (40.0, False)])
def test_analog_rails_of_the_0_to_5_v_input(tmp_path, bias, flag):
    def hook(t, io):
        if abs(t - 0.3) < 1e-9:
            io.peer.inject(force_bias_mv=bias)
    result, io, data = run_with(tmp_path, hook, duration=0.5)
    status = data["station_status"].astype(int)
    assert bool(np.any(status & Status.NONFINITE)) == flag


def test_tpdo_cob_ids_keep_bit_30_and_the_identity_is_checked():
    station, io, emulator = bring_up()
    try:
        assert emulator.drives[1].get(0x1800, 1) == 0x40000181
    finally:
        close(io)

    def other_product(emulator):
        emulator.drives[3].put(0x1018, 2, 0x12345678)
    with pytest.raises(DriveError, match="0x1018|product 0x12345678"):
        bring_up(before=other_product)


def test_every_setting_is_read_back():
    """A drive that keeps its old value (a read-only or clamped object) is refused, naming the object."""
    def clamps(emulator):
        drive = emulator.drives[1]
        original = drive.local.set_data

        def set_data(index, subindex, data, check_writable=False):
            if index == 0x6065:
                data = (1000).to_bytes(4, "little")       # the drive clamps the following-error window
            original(index, subindex, data, check_writable)
        drive.local.set_data = set_data
    with pytest.raises(DriveError, match="0x6065.*max following error"):
        bring_up(before=clamps)


# --- the bus-load budget ----------------------------------------------------------------------------------
def test_bus_budget_counts_frames_and_refuses_what_the_bus_cannot_carry():
    assert frame_bits(0) == 47 and frame_bits(8) == 111 and frame_bits(8, worst_case=True) == 111 + 24
    b500 = bus_budget(0.002, 1_000_000)
    b1k = bus_budget(0.001, 1_000_000)
    # SYNC, 2 screw RPDO (6 B) + TPDO (8 B) every SYNC, the brush's 1/brush_every, the IR frame
    expected = 47 + 2 * (frame_bits(6) + frame_bits(8)) + frame_bits(8) + 2 * frame_bits(6) / 10
    assert b1k["bits"] == pytest.approx(expected)
    assert b1k["load"] < 0.65 and b500["load"] < 0.35
    assert legacy_budget_bits(worst_case=True) > 1000 * 1.2      # the old map: over 1 ms at 1 Mbit/s
    fast = dataclasses.replace(BENCH, control_rate=2000.0)
    from ropeclean_drake.hardware.bus import check_budget
    with pytest.raises(ConfigError, match="bus cannot carry"):
        check_budget(fast)
    check_budget(dataclasses.replace(BENCH, control_rate=1000.0))   # 1 kHz fits with the slimmed map


def test_emulator_runs_without_internal_errors(tmp_path):
    result, io, data = run_with(tmp_path, lambda t, io: None, duration=0.5)
    assert io.peer.errors == 0 and result.stopped_by == "end"


@pytest.mark.skipif(not VENDOR_EDS.is_file(), reason="the maker's EDS (shared/reference) is not here")
def test_bench_comes_up_on_drives_built_from_the_makers_eds():
    bench = dataclasses.replace(BENCH, drives=dataclasses.replace(BENCH.drives, object_dictionary=str(VENDOR_EDS)))
    station, io, emulator = bring_up(bench=bench)
    try:
        assert all(drive.enabled for drive in emulator.drives.values())
        assert all(emulator.drives[n].referenced for n in bench.drives.screw_nodes)
    finally:
        close(io)


def test_bus_monitor_reads_socketcan_error_frames():
    import can

    from ropeclean_drake.hardware.bus import BusMonitor

    def frame(cls, data):
        return can.Message(is_error_frame=True, arbitration_id=0x20000000 | cls, data=bytes(data), is_extended_id=True)
    monitor = BusMonitor(None, max_errors=5, window=1.0)
    for _ in range(5):
        monitor.on_message_received(frame(0x04, [0, 0x08, 0, 0, 0, 0, 96, 0]))      # warning level: counted
    assert not monitor.faulted()
    monitor.on_message_received(frame(0x200, [0, 0, 0, 0, 0, 0, 130, 4]))          # TX counter 130: passive
    assert monitor.faulted() and monitor.counters == (130, 4)
    off = BusMonitor(None, max_errors=5, window=1.0)
    off.on_message_received(frame(0x40, [0] * 8))
    assert off.faulted() and off.bus_off
