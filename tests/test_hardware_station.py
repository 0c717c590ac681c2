"""Hardware I/O over the emulated bench: ports, object dictionary, parity with simulation, faults."""

from pathlib import Path

import numpy as np
import pytest

from ropeclean_drake.hardware.config import BenchConfig
from ropeclean_drake.emulator.bench import EmulatedBench
from ropeclean_drake.emulator.faults import KINDS, REALTIME_ONLY
from ropeclean_drake.hardware.epos2 import DriveError
from ropeclean_drake.realtime.runner import read_log, run_bench
from ropeclean_drake.scenarios import load_scenario, run_scenario
from ropeclean_drake.station import Status, StationConfig, make_station, port_signature
from ropeclean_drake.station.config import HardwareStationConfig

REPO = Path(__file__).resolve().parent.parent
VENDOR_EDS = REPO.parent / "shared" / "reference" / "epos2_70_10_vendor.eds"


def test_hardware_ports_are_a_subset_of_the_simulated_ones():
    hardware = port_signature(make_station(StationConfig(kind="hardware", hardware=HardwareStationConfig(emulate=True))))
    simulated = port_signature(make_station(StationConfig(kind="multibody")))
    assert set(hardware) == {n for n in simulated if not n.startswith("sim.")}
    assert all(simulated[n] == hardware[n] for n in hardware)


@pytest.mark.skipif(not VENDOR_EDS.is_file(), reason="the maker's EDS (shared/reference) is not here")
def test_object_dictionary_agrees_with_the_makers_eds():
    import canopen
    ours = canopen.import_od(str(REPO / "hardware" / "epos2_70_10.eds"), node_id=1)
    theirs = canopen.import_od(str(VENDOR_EDS), node_id=1)
    checked = 0
    for obj in ours.values():
        if obj.index < 0x1000:
            continue
        entries = [(0, obj)] if isinstance(obj, canopen.objectdictionary.ODVariable) else obj.subindices.items()
        for sub, var in entries:
            ref = theirs[obj.index] if isinstance(obj, canopen.objectdictionary.ODVariable) else theirs[obj.index][sub]
            assert (var.data_type, var.access_type) == (ref.data_type, ref.access_type), (hex(obj.index), sub)
            assert var.default == ref.default, (hex(obj.index), sub)     # the maker's defaults: RPDO1-4 valid, ...
            checked += 1
    assert checked >= 150
    for index in (0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C, 0x2062, 0x60FF, 0x207C, 0x1016, 0x1017, 0x1018,
                  0x6007, 0x6065, 0x607D, 0x6098, 0x2081, 0x1403, 0x1603, 0x1803, 0x1A03):
        assert index in ours


@pytest.mark.slow
def test_emulated_bench_matches_the_direct_simulation(tmp_path):
    """0.1 Hz / 30 mm with FTIC+DOB, its first 5 s of the wall's sine: force STD over CAN within 15 % of
    the simulation's."""
    import dataclasses
    bench = run_bench(scenario="sim_sine_0.1hz_30mm", mode="ftic+dob", realtime=False, duration=6.0,
                      log_path=tmp_path / "test_bench.csv")
    assert bench.stopped_by == "end" and bench.rows in (3000, 3001)
    std_bench = bench.force[bench.t >= 1.0].std()
    short = dataclasses.replace(load_scenario("sim_sine_0.1hz_30mm"), duration=6.0)
    direct = run_scenario(short, "ftic+dob", "linear").metrics["std"]
    assert abs(std_bench / direct - 1) < 0.15, (std_bench, direct)


def statuses(result):
    data = read_log(result.log)
    return data["station_status"].astype(int), data["time"]


FAULTS = {
    "emcy": (dict(emcy_node=1), Status.DRIVE_FAULT, True),
    "heartbeat": (dict(heartbeat_lost={2}), Status.COMMUNICATION, True),
    "error_burst": (dict(error_frames=20), Status.COMMUNICATION, True),
    "bus_off": (dict(bus_off=True), Status.COMMUNICATION, True),
    "lost_frames": (dict(drop_probability=1.0), Status.STALE_SENSOR, False),
    "out_of_range": (dict(force_out_of_range=True), Status.NONFINITE, False),
}


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_faults_raise_the_status_promptly(name, tmp_path):
    change, flag, stops = FAULTS[name]

    def inject(t, io):
        if t >= 0.3 and not getattr(io, "_injected", False):
            io.peer.inject(**change)
            io._injected = True

    result = run_bench(scenario="sim_sine_0.1hz_30mm", mode="ftic+dob", realtime=False, duration=1.0,
                       log_path=tmp_path / "log.csv", on_cycle=inject)
    status, t = statuses(result)
    flagged = t[(status & flag) != 0]
    assert flagged.size, f"{name}: {Status(flag).name} never raised"
    limit = 0.05 + (0.16 if name == "heartbeat" else 0.03)   # heartbeat: 3 x 50 ms timeout
    assert flagged[0] - 0.3 <= limit, (name, flagged[0])
    assert result.stopped_by.startswith("fault") == stops
    assert np.all(status[t < 0.3] == 0)


def test_sdo_timeout_refuses_to_start():
    bench = BenchConfig.load("hardware/bench.yaml")
    emulator = EmulatedBench(bench)
    emulator.inject(sdo_silent=True)
    from ropeclean_drake.hardware.station import CanIo
    network = emulator.connect_master()
    try:
        with pytest.raises(DriveError, match="SDO"):
            CanIo(bench, network, (0.5, 0.5))
    finally:
        network.disconnect()
        emulator.close()


def test_interrupt_closes_the_log_and_stops(tmp_path):
    when = []

    def interrupt(t, io):
        if t >= 0.4:
            when.append(t)
            raise KeyboardInterrupt

    result = run_bench(scenario="sim_sine_0.1hz_30mm", mode="ftic", realtime=False, duration=2.0,
                       log_path=tmp_path / "log.csv", on_cycle=interrupt)
    assert result.stopped_by == "interrupt"
    status, t = statuses(result)
    period = BenchConfig.load().period
    assert abs(t[-1] - when[0]) <= period + 1e-9                     # complete up to the stop
    assert result.rows == len(t) and np.allclose(np.diff(t), period)  # no sample lost


def test_tare_zeroes_the_bias_when_the_unit_starts_off_the_wall(tmp_path):
    import dataclasses
    import yaml
    from ropeclean_drake.config import to_dict
    bench = BenchConfig.load("hardware/bench.yaml")
    bench = dataclasses.replace(bench, load_cells=dataclasses.replace(bench.load_cells, tare=True))
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(to_dict(bench)))
    station = make_station(StationConfig(kind="hardware", initial_force=0.0,
                                          hardware=HardwareStationConfig(bench=str(path), emulate=True)))
    context = station.CreateDefaultContext()
    force = station.GetOutputPort("load_cell.force_measured").Eval(context)
    assert np.allclose(force, 0.0, atol=0.1)        # bias (35, -20 mV) removed
    io = station.GetSubsystemByName("can_io")
    io.peer.close()
    io.network.disconnect()


REALTIME_MISS_LIMIT = 0.05   # a real-time episode with more of its periods missed than this judged nothing


def assert_episode_passed(episode, workdir, realtime: bool):
    """``episode`` passed; a real-time one that failed while its own log shows the loop missing more than
    ``REALTIME_MISS_LIMIT`` of its deadlines on a loaded machine (a load average of at least one a core:
    the drives' clock ran on without the master) is skipped, not failed, with both measured. On a quiet
    machine a loop too slow for its deadlines fails."""
    import os
    if episode.passed or not realtime:
        assert episode.passed, episode
        return
    if episode.stopped_by.startswith("slow host"):     # the runner measured it: the host cannot hold the rate
        pytest.skip(f"{episode.stopped_by.split(';')[0]} ({os.getloadavg()[0]:.1f} load average)")
    logs = sorted(workdir.glob(f"episode_{episode.kind}_*.csv"))
    period = BenchConfig.load().period
    lateness = np.atleast_1d(read_log(logs[-1])["lateness"]) if logs else np.zeros(0)
    missed = float(np.mean(lateness > period)) if lateness.size else 0.0
    load = os.getloadavg()[0]
    if missed > REALTIME_MISS_LIMIT and load >= (os.cpu_count() or 1):
        pytest.skip(f"the machine is too loaded (load {load:.1f}) to judge a real-time episode: {missed:.0%} of "
                    f"its periods missed their deadline ({episode.problems})")
    assert episode.passed, (episode, f"{missed:.1%} of the periods missed at a load of {load:.1f}")


@pytest.mark.parametrize("kind", [pytest.param(kind, marks=pytest.mark.realtime) if kind in REALTIME_ONLY else kind
                                  for kind in KINDS])
def test_fault_episode(kind, tmp_path):
    """One randomised episode of each kind (examples/fault_injection.py runs 204); master loss on
    the real-time path, which it needs."""
    from ropeclean_drake.realtime.episodes import run_episode
    realtime = kind in REALTIME_ONLY
    assert_episode_passed(run_episode(kind, seed=3, workdir=tmp_path, realtime=realtime), tmp_path, realtime)


@pytest.mark.realtime
@pytest.mark.parametrize("kind", ["emcy", "lost_frames", "drive_quick_stop", "interrupt"])
def test_fault_episode_on_the_real_time_path(kind, tmp_path):
    """Paced at real time against the emulator's own clock and modelled bus, not lock-step."""
    from ropeclean_drake.realtime.episodes import run_episode
    assert_episode_passed(run_episode(kind, seed=5, workdir=tmp_path, realtime=True), tmp_path, True)


def test_bench_command_runs_emulated(tmp_path, capsys):
    from ropeclean_drake.cli import main
    log = tmp_path / "bench.csv"
    assert main(["bench", "--emulate", "--fast", "--duration", "1.0", "--log", str(log)]) == 0
    out = capsys.readouterr().out
    assert "stopped by: end" in out and log.stat().st_size > 10000
