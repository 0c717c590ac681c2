"""The bench runner: the controller diagram on the hardware station, paced in real time.

``run_bench`` wires the hardware station (real or emulated), the controller of ``mode`` and the
scenario's force reference and brush speed; paces the Drake ``Simulator`` at real time (or runs
as fast as the emulated bench allows); writes every sample (time, commands, measurements,
status, wall-clock lateness) to a CSV log as it goes, flushed every 0.1 s and closed cleanly on
Ctrl-C, on an error and at the end; counts deadline misses; and stops in order: retract the
unit, then disable the drives.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

LOG_COLUMNS = ["time", "wall_time", "lateness", "q_cmd_1", "q_cmd_2", "q_1", "q_2", "force_1", "force_2",
               "ir_1", "ir_2", "ir_3", "ir_4", "station_status", "controller_status", "safety_mode", "safety_reason"]
INPUTS = (("q_cmd", 2), ("q", 2), ("force", 2), ("ir", 4), ("station_status", 1), ("controller_status", 1),
          ("safety_mode", 1), ("safety_reason", 1))


class SampleLog(LeafSystem):
    """Writes one CSV row per control period; tracks lateness against the wall clock."""

    def __init__(self, path: Path, period: float, realtime: bool):
        super().__init__()
        self.period = period
        self.realtime = realtime
        self.file = open(path, "w", newline="")
        self.writer = csv.writer(self.file)
        self.writer.writerow(LOG_COLUMNS)
        self.rows = 0
        self.misses = 0
        self.lateness = []
        self.start = None
        self._inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in INPUTS}
        self.DeclarePeriodicPublishEvent(period, 0.0, self.Write)

    def Write(self, context):
        now = time.perf_counter()
        if self.start is None:
            self.start = now - context.get_time()
        late = (now - self.start) - context.get_time()
        if self.realtime:
            self.lateness.append(late)
            if late > self.period:
                self.misses += 1
        values = [self._inputs[n].Eval(context) for n, _ in INPUTS]
        self.writer.writerow([f"{context.get_time():.6f}", f"{now - self.start:.6f}", f"{late:.6f}",
                              *(f"{v:.7g}" for arr in values for v in arr)])
        self.rows += 1
        if self.rows % max(1, int(0.1 / self.period)) == 0:
            self.file.flush()

    def close(self):
        if not self.file.closed:
            self.file.flush()
            self.file.close()


@dataclasses.dataclass
class BenchResult:
    log: Path
    rows: int
    duration: float
    wall_time: float
    misses: int
    lateness: np.ndarray
    stopped_by: str        # "end", "interrupt", "error: ...", "fault: ..."
    force: np.ndarray
    t: np.ndarray


def run_bench(bench_path="hardware/bench.yaml", scenario="sim_sine_0.1hz_30mm", mode="ftic+dob",
              emulate: bool = True, realtime: bool = True, duration: float | None = None,
              log_path="results/bench_log.csv", control_rate: float | None = None, on_cycle=None) -> BenchResult:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from ..brush import rpm_to_rad_s
    from ..config import to_dict
    from ..control import ControllerConfig, make_controller
    from ..scenarios import load_scenario
    from ..station import StationConfig, make_station
    from ..station.status import Status
    from .config import BenchConfig

    bench = BenchConfig.load(bench_path)
    if control_rate is not None:
        bench = dataclasses.replace(bench, control_rate=control_rate)
    period = bench.period
    scen = load_scenario(scenario)
    duration = scen.duration if duration is None else duration
    import tempfile
    import yaml
    bench_file = Path(tempfile.mkstemp(suffix=".yaml")[1])
    bench_file.write_text(yaml.safe_dump(to_dict(bench)))
    station_config = StationConfig(kind="hardware", bench=str(bench_file), emulate=emulate,
                                   emulated_wall=[to_dict(c) for c in scen.wall] if emulate else None,
                                   initial_force=scen.force_reference)
    station_config.brush.preset = scen.brush
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(station_config))
    io = station.GetSubsystemByName("can_io")
    io.lockstep = emulate and not realtime
    controller = builder.AddNamedSystem("controller", make_controller(
        ControllerConfig(mode=mode, gains=scen.gains, control_period=period, hold_input=True,
                         max_nut_speed=bench.limits.max_nut_speed)))
    for name in ("load_cell.force_measured", "ball_screw.position_measured"):
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    from .. import kinematics
    from ..safety import SafetyConfig, add_supervisor
    geom = station_config.load_geometry()
    safety = SafetyConfig(force_reference=scen.force_reference, force_factor=bench.limits.force_factor,
                          load_cell_capacity=bench.load_cells.capacity, ir_obstacle=bench.limits.ir_obstacle,
                          max_nut_speed=bench.limits.max_nut_speed)
    supervisor = add_supervisor(builder, station, controller, geom, safety, period,
                                kinematics.inverse(geom, *station_config.initial_pose))
    ref = builder.AddNamedSystem("force_reference", ConstantVectorSource(np.full(2, scen.force_reference)))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("force_reference"))
    brush = builder.AddNamedSystem("brush_speed", ConstantVectorSource([rpm_to_rad_s(scen.brush_rpm)]))
    builder.Connect(brush.get_output_port(), station.GetInputPort("brush.speed_command"))
    log_path = Path(log_path)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = builder.AddNamedSystem("log", SampleLog(log_path, period, realtime))
    # the command the drives get: the supervisor's output
    builder.Connect(builder.GetSubsystemByName("safety_outputs").get_output_port(4), log.GetInputPort("q_cmd"))
    builder.Connect(supervisor.mode_port, log.GetInputPort("safety_mode"))
    builder.Connect(supervisor.reason_port, log.GetInputPort("safety_reason"))
    for port, name in (("ball_screw.position_measured", "q"), ("load_cell.force_measured", "force"),
                       ("ir.distance_measured", "ir"), ("station.status", "station_status")):
        builder.Connect(station.GetOutputPort(port), log.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("controller.status"), log.GetInputPort("controller_status"))
    simulator = Simulator(builder.Build())
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    stopped_by = "end"
    start = time.perf_counter()
    try:
        simulator.Initialize()
        t = 0.0
        while t < duration - 1e-9:
            t = min(duration, t + 0.05)
            simulator.AdvanceTo(t)
            status = int(station.GetOutputPort("station.status").Eval(station.GetMyContextFromRoot(simulator.get_context()))[0])
            if on_cycle is not None:
                on_cycle(t, io)
            if status & (Status.DRIVE_FAULT | Status.COMMUNICATION):
                stopped_by = f"fault: {Status.describe(status)}"
                break
    except KeyboardInterrupt:
        stopped_by = "interrupt"
    except Exception as err:  # noqa: BLE001 - every error must still stop the unit and close the log
        stopped_by = f"error: {err}"
    finally:
        wall = time.perf_counter() - start
        log.close()
        try:
            io.stop(retract_position=kinematics.inverse(geom, geom.x1_min, 0.0))
        finally:
            if io.emulator is not None:
                io.emulator.close()
            io.network.disconnect()
            bench_file.unlink(missing_ok=True)
    data = np.genfromtxt(log_path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    force = np.column_stack([data["force_1"], data["force_2"]]) if data.size else np.zeros((0, 2))
    return BenchResult(log_path, int(data.size), duration, wall, log.misses, np.asarray(log.lateness),
                       stopped_by, force, data["time"] if data.size else np.zeros(0))
