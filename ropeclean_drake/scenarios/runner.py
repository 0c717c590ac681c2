"""Closing the loop on a scenario: station + controller + disturbance, logged at the control rate."""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    Multiplexer,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from ..analysis.metrics import force_metrics, steady_window
from ..config import ConfigError, layered
from ..control import ControllerConfig, make_controller
from ..control.dob import dob_error_stats, lumped_disturbance
from ..control.smc import reaching_report
from ..model.units import rpm_to_rad_s
from ..physics import kinematics
from ..physics.brush import BrushConfig
from ..physics.disturbances import add_disturbance_source
from ..safety import SafetyConfig, add_supervisor
from ..station import STATION_KINDS, StationConfig, make_station
from .catalog import load_scenario

PROGRESS_STEP = 0.5   # s of simulated time between two calls of run_scenario's progress


@dataclasses.dataclass
class Result:
    scenario: str
    mode: str
    plant: str
    t: np.ndarray
    force: np.ndarray            # (N, 2) true contact force, N
    force_measured: np.ndarray   # (N, 2) load cells
    command: np.ndarray          # (N, 2) nut commands, m
    status: np.ndarray           # (N,) controller status | station status
    metrics: dict
    extras: dict = dataclasses.field(default_factory=dict)
    wall_time: float = 0.0


class SignalLog:
    """Several output ports logged every ``period`` by one Multiplexer and one C++ log sink (one
    publish event a period, not one per signal). ``read(context)`` gives {name: (times, (N, size))}."""

    def __init__(self, builder, ports: dict, period: float, name: str):

        sizes = [port.size() for port in ports.values()]
        mux = builder.AddNamedSystem(f"{name}_signals", Multiplexer(sizes))
        for i, port in enumerate(ports.values()):
            builder.Connect(port, mux.get_input_port(i))
        self._sink = LogVectorOutput(mux.get_output_port(), builder, period)
        self._sink.set_name(name)
        edges = np.cumsum([0] + sizes)
        self._rows = {key: slice(a, b) for key, a, b in zip(ports, edges[:-1], edges[1:])}

    def read(self, context) -> dict:
        log = self._sink.FindLog(context)
        times, values = log.sample_times(), log.data().T
        return {key: (times, values[:, rows]) for key, rows in self._rows.items()}


def run_scenarios(jobs, threads: int = 1, **options) -> list:
    """``run_scenario`` for each job (a (scenario, mode, plant) tuple), in ``threads`` threads of this
    process; results in the order of ``jobs``. A simulated closed loop has no Python system at run
    time, so ``Simulator.AdvanceTo`` runs without the GIL and the threads run in parallel (building
    each diagram does take the GIL). Results do not depend on ``threads``."""
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    jobs = [tuple(job) for job in jobs]
    if threads == 1:
        return [run_scenario(*job, **options) for job in jobs]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(lambda job: run_scenario(*job, **options), jobs))


def closed_loop(builder, station, controller, scenario, station_config, supervised: bool = False,
                operator_schedule=None, safety=None):
    """Wire station, controller (through the safety supervisor if ``supervised`` or ``safety``, a
    ``SafetyConfig``, is given) and the scenario's sources into ``builder``, by port name: the one
    wiring of ``run_scenario`` and the bench runner. The wall's disturbance goes to a station that
    has ``sim.wall_offset`` (a simulated one). Returns the supervisor or None."""
    for name in ("load_cell.force_measured", "ball_screw.position_measured"):
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    supervisor = None
    if supervised or safety is not None:
        geom = station_config.load_geometry()
        operator = None
        if operator_schedule:
            times = [0.0] + [float(t) for t, _ in operator_schedule] + [scenario.duration + 1.0]
            values = [1.0] + [float(v) for _, v in operator_schedule] + [float(operator_schedule[-1][1])]
            source = TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, np.array([values])))
            operator = builder.AddNamedSystem("operator_switch", source).get_output_port()
        supervisor = add_supervisor(builder, station, controller, geom,
                                    safety or SafetyConfig(force_reference=scenario.force_reference),
                                    station_config.control_period, kinematics.inverse(geom, *station_config.initial_pose),
                                    operator_port=operator)
    else:
        builder.Connect(controller.GetOutputPort("ball_screw.position_command"),
                        station.GetInputPort("ball_screw.position_command"))
    ref = builder.AddNamedSystem("force_reference", ConstantVectorSource(np.full(2, scenario.force_reference)))
    builder.Connect(ref.get_output_port(), controller.GetInputPort("force_reference"))
    if station.HasInputPort("sim.wall_offset"):
        wall = add_disturbance_source(builder, scenario.disturbance, scenario.duration, station_config.control_period)
        builder.Connect(wall, station.GetInputPort("sim.wall_offset"))
    brush = builder.AddNamedSystem("brush_speed", ConstantVectorSource([rpm_to_rad_s(scenario.brush_rpm)]))
    builder.Connect(brush.get_output_port(), station.GetInputPort("brush.speed_command"))
    return supervisor


def dob_report(t, force, extras, controller_config, scenario, station_config) -> dict:
    """The DOB's estimation error against the true lumped disturbance (``dob.lumped_disturbance``,
    from the noiseless force), and in the SMC mode the reaching report of ``smc.reaching_report``,
    over the metrics window. Keys prefixed ``dob_`` / ``smc_``; errors in m."""

    period = station_config.control_period
    _, applied = extras["applied_correction"]
    times, d_hat = extras["dob_estimate"]
    # the controller's force sample lags the true force by two periods (load cell, force stage)
    lag = 2
    f_true = np.zeros_like(applied)
    n = min(len(force), len(applied) - lag)
    f_true[lag:lag + n] = force[:n] - station_config.initial_force
    d = lumped_disturbance(f_true, applied, period, controller_config.dob.delay_steps)
    # d_hat estimates z^-n d: compare like with like
    delay = controller_config.dob.delay_steps
    error = np.full_like(d_hat, np.nan)
    error[delay:] = d[:len(d) - delay] - d_hat[delay:]
    start, end = scenario.metrics_window
    keep = (times >= start) & (times <= end)
    out = {}
    if "smc_sliding" in extras:
        report = reaching_report(extras["smc_sliding"][1][keep], controller_config.smc, error[keep])
        out.update({f"smc_{k}": v for k, v in report.items()})
    else:
        out.update(dob_error_stats(error[keep]))
    return out


def speed_limit_under(safety, controller_overrides=None) -> dict:
    """The controller's nut-speed limit under the supervisor ``safety`` (a ``SafetyConfig``, or None:
    no supervisor, no change): the supervisor's own, as the bench runner sets it. The supervisor
    clamps the speed of what it passes on; a controller allowed more would not see that clamp in
    its anti-windup (its DOB and integrators would take the clamped command for applied), and its
    loop would wind up against it. A controller limit above the supervisor's is refused."""
    if safety is None:
        return {}
    asked = (controller_overrides or {}).get("max_nut_speed")
    if asked is not None and asked > safety.max_nut_speed:
        raise ConfigError(f"controller.max_nut_speed {asked} m/s is above the supervisor's {safety.max_nut_speed} "
                          f"m/s: the supervisor's clamp would wind the controller up; use at most that")
    return {"max_nut_speed": safety.max_nut_speed}


def commanded_brush_rpm(scenario, brush) -> float:
    """The brush speed a controller is built for (it picks the design's ``brush_schedule`` stage):
    the scenario's commanded speed when the run's ``brush`` (a ``BrushConfig``) is active, else 0.
    The one rule of ``run_scenario``, ``montecarlo.tasks.run_draw`` and the bench runner."""
    return float(scenario.brush_rpm) if brush.active else 0.0


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One closed-loop run, typed and built once (``run_config``), never changed after it is checked:
    the scenario, the station's configuration (its kind is the run's ``plant``), the controller's
    (its ``mode``, and the brush stage it picks through ``brush_rpm``) and the supervisor's (None:
    unsupervised)."""
    scenario: object
    station: StationConfig
    controller: ControllerConfig
    safety: SafetyConfig | None = None

    @property
    def mode(self) -> str:
        return self.controller.mode

    @property
    def plant(self) -> str:
        return self.station.kind


def run_config(scenario, mode: str = "ftic+dob+smc", plant: str = "multibody", controller_overrides=None,
               station_overrides=None, supervised: bool = False) -> RunConfig:
    """The ``RunConfig`` of ``run_scenario``'s arguments, layered as Drake's
    ``yaml_load_typed(defaults=...)`` layers (``config.layered``): the station of kind ``plant``
    starting at the scenario's force with its brush and a noise sequence covering its duration, and
    the controller of ``mode`` with the scenario's gains (under the supervisor: its nut-speed limit,
    ``speed_limit_under``), each with the overrides (mappings or configs) laid over; the controller
    built for the brush's commanded speed (``commanded_brush_rpm``) unless the overrides name one."""
    scenario = load_scenario(scenario)
    station = layered(StationConfig(kind=plant, brush=BrushConfig(preset=scenario.brush),
                                    initial_force=scenario.force_reference, noise_horizon=scenario.duration + 1.0),
                      station_overrides, "station")
    safety = SafetyConfig(force_reference=scenario.force_reference) if supervised else None
    overrides = controller_overrides if isinstance(controller_overrides, (dict, type(None))) \
        else dataclasses.asdict(controller_overrides)
    controller = layered(ControllerConfig(mode=mode, gains=scenario.gains, hold_input=supervised,
                                          **speed_limit_under(safety, overrides)), overrides, "controller")
    if controller.brush_rpm is None:   # the brush's commanded speed picks the design's stage
        controller = dataclasses.replace(controller, brush_rpm=commanded_brush_rpm(scenario, station.brush))
    return RunConfig(scenario, station, controller, safety)


@dataclasses.dataclass
class ScenarioLoop:
    """The closed loop of a scenario, built and not yet run (``scenario_loop``)."""
    diagram: object
    station: object
    controller: object
    logs: list
    run: RunConfig

    @property
    def scenario(self):
        return self.run.scenario

    @property
    def station_config(self) -> StationConfig:
        return self.run.station

    @property
    def controller_config(self) -> ControllerConfig:
        return self.run.controller


def build_loop(run: RunConfig, meshcat=None, operator_schedule=None, extra=None) -> ScenarioLoop:
    """The Diagram of ``run`` (a ``RunConfig``), with its logs; ``extra(builder, station, controller,
    supervisor)`` adds systems of the caller's (a live log for the front panel) before it is built."""
    scenario, station_config, controller_config = run.scenario, run.station, run.controller
    mode = controller_config.mode
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(station_config, meshcat))
    controller = builder.AddNamedSystem("controller", make_controller(controller_config))
    supervisor = closed_loop(builder, station, controller, scenario, station_config, safety=run.safety,
                             operator_schedule=operator_schedule)
    dt = station_config.control_period
    fast = {"force": station.GetOutputPort("sim.true_contact_force"),
            "force_measured": station.GetOutputPort("load_cell.force_measured"),
            "command": controller.GetOutputPort("ball_screw.position_command"),
            "controller_status": controller.GetOutputPort("controller.status"),
            "station_status": station.GetOutputPort("station.status")}
    if "dob" in mode:   # what the DOB report (``dob_report``) reads
        fast.update({"dob_estimate": controller.GetOutputPort("dob.estimate"),
                     "applied_correction": controller.GetOutputPort("controller.applied_correction"),
                     "force_change": controller.GetOutputPort("controller.force_change")})
    if supervisor is not None:
        fast["safety_mode"], fast["safety_reason"] = supervisor.mode_port, supervisor.reason_port
    if "smc" in mode:
        fast["smc_sliding"] = controller.GetOutputPort("smc.sliding")
    logs = [SignalLog(builder, fast, dt, "log"),
            SignalLog(builder, {"x_dc": controller.GetOutputPort("impedance.x_dc"),
                                "stiffness": controller.GetOutputPort("impedance.stiffness")}, 0.01, "log_slow")]
    if extra is not None:
        extra(builder, station, controller, supervisor)
    return ScenarioLoop(builder.Build(), station, controller, logs, run)


def scenario_loop(scenario, mode: str = "ftic+dob+smc", plant: str = "multibody",
                  controller_overrides: dict | None = None, station_overrides: dict | None = None,
                  meshcat=None, supervised: bool = False, operator_schedule=None, extra=None) -> ScenarioLoop:
    """Build the Diagram ``run_scenario`` runs (its arguments; ``scenario`` may be a ``RunConfig``),
    with its logs."""
    run = scenario if isinstance(scenario, RunConfig) else run_config(
        scenario, mode, plant, controller_overrides, station_overrides, supervised)
    return build_loop(run, meshcat, operator_schedule, extra)


def run_scenario(scenario, mode: str = "ftic+dob+smc", plant: str = "multibody",
                 controller_overrides: dict | None = None, station_overrides: dict | None = None,
                 meshcat=None, supervised: bool = False, operator_schedule=None,
                 realtime: bool | float = False, progress=None, extra=None) -> "Result":
    """Run ``scenario`` (a Scenario or its name, or a ``RunConfig``: then the other configuration
    arguments are not used) with controller ``mode`` on station ``plant``.

    ``supervised``: put the safety supervisor (``ropeclean_drake.safety``) between the
    controller and the station; its mode and reason are logged in ``extras``.
    ``operator_schedule``: [(time, on)] steps of the operator's cleaning switch (supervised runs).
    ``realtime``: pace the simulation at real time (to watch it live in ``meshcat`` or the front
    panel), or a number: at that many times real time; a Meshcat recording does not need it.
    ``extra``: systems of the caller's (``build_loop``). ``progress(t)`` is told the simulated time every
    ``PROGRESS_STEP`` s (the run advanced in pieces at multiples of the control period: the same
    samples)."""
    loop = scenario_loop(scenario, mode, plant, controller_overrides, station_overrides, meshcat, supervised,
                         operator_schedule, extra)
    diagram, logs, scenario = loop.diagram, loop.logs, loop.scenario
    controller_config, station_config = loop.controller_config, loop.station_config
    mode, plant = loop.run.mode, loop.run.plant
    simulator = Simulator(diagram)
    if realtime:
        simulator.set_target_realtime_rate(1.0 if realtime is True else float(realtime))
    start = time.perf_counter()
    # Ctrl-C reaches only the main thread; elsewhere skip the per-step check, which takes the GIL
    interruptible = threading.current_thread() is threading.main_thread()
    steps = [scenario.duration] if progress is None else \
        [min(scenario.duration, PROGRESS_STEP * k) for k in range(1, math.ceil(scenario.duration / PROGRESS_STEP) + 1)]
    for t in steps:
        simulator.AdvanceTo(t, interruptible=interruptible)
        if progress is not None:
            progress(t)
    wall_time = time.perf_counter() - start
    data = {}
    for log in logs:
        data.update(log.read(simulator.get_context()))
    # The plant's sampled contact-force output has no value before its first step: drop t = 0.
    first = STATION_KINDS[plant].first_sample
    t = data["force"][0][first:]
    force = data["force"][1][first:]
    metrics = force_metrics(t, force, scenario.force_reference, scenario.metrics_window)
    steady = steady_window(scenario.wall, scenario.duration)   # a wall of sines: the same in the steady state
    if steady:
        steady_metrics = force_metrics(t, force, scenario.force_reference, steady)
        metrics.update({f"{key}_steady{side}": steady_metrics[f"{key}{side}"]
                        for key in ("max_min", "std") for side in ("", "_left", "_right")})
    extras = {name: data[name] for name in ("x_dc", "stiffness", "dob_estimate", "smc_sliding", "safety_mode",
                                             "safety_reason", "applied_correction", "force_change") if name in data}
    if "dob" in mode:
        metrics.update(dob_report(t, force, extras, controller_config, scenario, station_config))
    status = data["controller_status"][1][:, 0].astype(int) | data["station_status"][1][:, 0].astype(int)
    return Result(scenario.name, mode, plant, t, force, data["force_measured"][1][first:],
                  data["command"][1][first:], status[first:], metrics, extras, wall_time)
