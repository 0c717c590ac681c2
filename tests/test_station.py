"""Simulated stations against the port contract, the statics of Sec. 3.2 and the calibration of Eq. (4.23)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ropeclean_drake.physics import drive, dynamics, kinematics as k
from ropeclean_drake.analysis import sysid
from ropeclean_drake.physics.brush import BrushConfig
from ropeclean_drake.model.units import rpm_to_rad_s
from ropeclean_drake.config import ConfigError
from ropeclean_drake.physics.drive import disturbance_to_force
from ropeclean_drake.physics.disturbances import Disturbance, add_disturbance_source
from ropeclean_drake.physics.sensors import IrConfig, LoadCellConfig, ir_distances
from ropeclean_drake.station import CONTRACT_PORTS, StationConfig, Status, make_station, port_signature
from ropeclean_drake.station.multibody import build_multibody_station

QUIET = LoadCellConfig(noise_std=0.0)


def closed(station, q_cmd, wall=None, brush_speed=0.0, duration=1.0):
    """Station with constant command and an optional disturbance; returns (builder, station)."""
    builder = DiagramBuilder()
    st = builder.AddSystem(station)
    cmd = builder.AddSystem(ConstantVectorSource(np.asarray(q_cmd, float)))
    builder.Connect(cmd.get_output_port(), st.GetInputPort("ball_screw.position_command"))
    if wall is None:
        w = builder.AddSystem(ConstantVectorSource(np.zeros(2))).get_output_port()
    else:
        w = add_disturbance_source(builder, wall, duration)
    builder.Connect(w, st.GetInputPort("sim.wall_offset"))
    b = builder.AddSystem(ConstantVectorSource([brush_speed]))
    builder.Connect(b.get_output_port(), st.GetInputPort("brush.speed_command"))
    return builder, st


@pytest.mark.parametrize("kind", ["multibody", "linear"])
def test_station_exports_the_contract_ports(kind):
    sig = port_signature(make_station(StationConfig(kind=kind)))
    assert sig == {name: (d, size) for name, (d, size, _) in CONTRACT_PORTS.items()}


def test_rest_actuator_forces_match_virtual_work(geom):
    """Wall pressing 30 N on each pad at rest: servo forces = dynamics prediction (1 %).

    Then a tilted wall (pads at about 22 and 38 N): the same, with unequal nut forces."""
    config = StationConfig(load_cell=QUIET, initial_pose=(0.30, math.radians(4)))
    station, handles = build_multibody_station(config)
    q0 = k.inverse(geom, *config.initial_pose)
    tilt = Disturbance.from_data([{"kind": "step", "channel": "angle", "amplitude": 0.005, "start": 2.0}])
    builder, st = closed(station, q0, tilt, duration=8.0)
    sim = Simulator(builder.Build())
    servo = station.GetSubsystemByName("drive_servo")
    servo_ctx = servo.GetMyMutableContextFromRoot(sim.get_mutable_context())
    servo_ctx.SetDiscreteState(np.zeros(2))        # start from no holding force at all
    for t_end, check in ((2.0, lambda f: np.allclose(f, 30.0, atol=0.05)),
                         (8.0, lambda f: f[0] - f[1] > 12.0)):
        sim.AdvanceTo(t_end)
        tau = servo.get_output_port().Eval(servo.GetMyContextFromRoot(sim.get_context()))
        force = st.GetOutputPort("sim.true_contact_force").Eval(st.GetMyContextFromRoot(sim.get_context()))
        assert check(force), force
        assert np.allclose(tau, dynamics.actuator_forces(geom, q0, force), rtol=0.01)


def test_loop_closure_holds_over_a_disturbance_run(geom):
    wall = Disturbance.from_data([
        {"kind": "sine", "amplitude": 0.010, "frequency": 0.4},
        {"kind": "sine", "channel": "angle", "amplitude": math.radians(2.0), "frequency": 0.1},
    ])
    config = StationConfig(load_cell=QUIET, brush=BrushConfig(preset="general"))
    station, handles = build_multibody_station(config)
    builder, st = closed(station, k.inverse(geom, *config.initial_pose), wall, rpm_to_rad_s(100), 20.0)
    sim = Simulator(builder.Build())
    worst = []

    def monitor(root_context):
        worst.append(handles.closure_error(handles.plant.GetMyContextFromRoot(root_context)))
        from pydrake.systems.framework import EventStatus
        return EventStatus.Succeeded()

    sim.set_monitor(monitor)
    sim.AdvanceTo(20.0)
    force = st.GetOutputPort("sim.true_contact_force").Eval(st.GetMyContextFromRoot(sim.get_context()))
    assert len(worst) > 10000 and max(worst) < 1e-6
    assert np.all(force > 0)


@pytest.mark.slow
def test_multibody_station_matches_the_identified_plant():
    """Sec. 4.2.1.1 experiment (8 mm, 0.1-1.5 Hz, two periods at each after the settling) on the
    multibody station: Pn within 10 % / 10 deg,
    and the two-pole-one-zero fit of the thesis's family (a1, b0 held) inside the band of (4.23)."""
    fr = sysid.frequency_response_experiment(StationConfig(kind="multibody"), threads=2, measure_periods=2)
    ratio = fr.response / sysid.thesis_nominal_plant().frequency_response(fr.freqs_hz)
    assert len(fr.freqs_hz) >= 6
    assert np.all(np.abs(np.abs(ratio) - 1) < 0.10)
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 10.0)
    fit = sysid.fit_two_pole_one_zero(fr.freqs_hz, fr.response, delay=2.5e-3, fixed=sysid.THESIS_FAMILY)
    band = sysid.inside_thesis_band(fit)
    assert band["b1"]["inside"] and band["a0"]["inside"], band


def wall_run(config, wall, duration: float):
    """(t, true force (N, 2), nut positions (m, 2)) of ``config``'s station holding its start pose
    while the wall moves by ``wall`` (disturbance components)."""
    geom = config.load_geometry()
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(config))
    q0 = k.inverse(geom, *config.initial_pose)
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.array(q0))).get_output_port(),
                    station.GetInputPort("ball_screw.position_command"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(1))).get_output_port(),
                    station.GetInputPort("brush.speed_command"))
    builder.Connect(add_disturbance_source(builder, Disturbance.from_data(wall), duration, config.control_period),
                    station.GetInputPort("sim.wall_offset"))
    force = LogVectorOutput(station.GetOutputPort("sim.true_contact_force"), builder, config.control_period)
    nuts = LogVectorOutput(station.GetOutputPort("ball_screw.position_measured"), builder, config.control_period)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    f, q = force.FindLog(simulator.get_context()), nuts.FindLog(simulator.get_context())
    return f.sample_times(), f.data().T, q.data().T


def test_the_thesis_disturbance_model_is_pn_at_the_plants_input():
    """``contact.disturbance: plant-input`` (Eq. 4.18-4.21): with the command held, a 5 mm, 0.4 Hz
    wall gives F - F0 = Pn w, against python-control's forced response of Pn (within 1 % of its peak,
    the 1 ms sampling aside), and leaves the nuts where they were. On a fast wall step the default model,
    the wall pushing the pad through the contact onto the yielding servo, peaks twice as high."""
    import control

    from ropeclean_drake.model.loops import nominal_plant
    wall = [{"kind": "sine", "amplitude": 0.005, "frequency": 0.4, "start": 0.5}]
    quiet = {"kind": "linear", "load_cell": {"noise_std": 0.0}, "ir": {"noise_std": 0.0}}
    thesis = StationConfig.from_yaml({**quiet, "contact": {"disturbance": "plant-input"}})
    t, force, nuts = wall_run(thesis, wall, 4.0)
    w = Disturbance.from_data(wall).evaluate(t)[:, 0]
    expected = control.forced_response(nominal_plant(), t, w).outputs
    peak = np.max(np.abs(expected))
    late = t > 1.5
    assert np.max(np.abs(force[late, 0] - thesis.initial_force - expected[late])) < 0.01 * peak
    assert np.ptp(nuts[:, 0]) < 1e-12
    # a 30 mm step over 20 ms: Pn's own overshoot (69.6 N above F0, settling at ke w = 68.7 N), against
    # the default model's contact damping pushing the pad (136 N) onto a servo that yields 10 mm
    step = [{"kind": "step", "amplitude": 0.03, "start": 0.5, "rise_time": 0.02}]
    _, thesis_step, thesis_nuts = wall_run(thesis, step, 2.0)
    _, pushed_step, pushed_nuts = wall_run(StationConfig.from_yaml(quiet), step, 2.0)
    ke_w = thesis.contact.stiffness * 0.03
    assert thesis_step[-1, 0] - thesis.initial_force == pytest.approx(ke_w, rel=2e-3)
    assert np.max(thesis_step[:, 0]) - thesis.initial_force < 1.05 * ke_w < 0.6 * (np.max(pushed_step[:, 0]) - 30.0)
    assert np.ptp(thesis_nuts[:, 0]) < 1e-12 and np.ptp(pushed_nuts[:, 0]) > 5e-3
    with pytest.raises(ConfigError, match="plant-input"):
        StationConfig.from_yaml({"kind": "multibody", "contact": {"disturbance": "plant-input"}})


def test_linear_station_is_pn_with_the_sampling_delay():
    """Linear station: |H| = |Pn| within 1 %; phase = Pn's less the 2.5-step 1 kHz pipeline delay.

    The delay is the half step of the held command, the hold itself and the load-cell sample."""
    config = StationConfig(kind="linear")
    fr = sysid.frequency_response_experiment(config)
    ratio = fr.response / sysid.thesis_nominal_plant().frequency_response(fr.freqs_hz)
    delay = 2.5 * config.control_period
    assert np.all(np.abs(np.abs(ratio) - 1) < 0.01)
    assert np.allclose(np.degrees(np.angle(ratio)), -360 * fr.freqs_hz * delay, atol=0.1)


def test_linear_station_moves_within_the_band_when_perturbed():
    """b1 doubled (the contact's damping: b1 = be a0) and a0 +2 %, the corner of the band of
    Eq. (4.23): the station follows exactly."""
    config = StationConfig.from_yaml("kind: linear\nlinear: {a0_scale: [1.02, 1.02]}\ncontact: {damping: 124.0}")
    measured = sysid.measure_at(config, 1.0)
    pn = sysid.thesis_nominal_plant()
    corner = sysid.TwoPoleOneZero(2 * pn.b1, pn.b0, pn.a1, 1.02 * pn.a0).frequency_response(1.0)
    delay = np.exp(-2j * math.pi * 1.0 * 2.5 * config.control_period)
    assert abs(measured / (corner * delay) - 1) < 0.005
    assert abs(measured / (pn.frequency_response(1.0) * delay) - 1) > 0.05
    with pytest.raises(ConfigError, match="outside the thesis's band"):
        StationConfig.from_yaml("kind: linear\ncontact: {damping: 155.0}")


@pytest.mark.parametrize("kind", ["multibody", "linear"])
def test_brush_adds_force_at_its_rotation_frequency(geom, kind):
    config = StationConfig(kind=kind, load_cell=QUIET, brush=BrushConfig(preset="general"))
    builder, st = closed(make_station(config), k.inverse(geom, *config.initial_pose), brush_speed=rpm_to_rad_s(100))
    log = LogVectorOutput(st.GetOutputPort("sim.true_contact_force"), builder, 1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(4.0)
    data = log.FindLog(sim.get_context())
    t, f = data.sample_times(), data.data()[0]
    amp = abs(sysid.lock_in(t[t > 1.0], f[t > 1.0], 100 / 60))
    # 3 mm of eccentricity reaches the load cell through the contact, less what the servo yields.
    s = 2j * math.pi * 100 / 60
    ke, be = 2290.0, 62.0
    if kind == "linear":   # one side: drive.disturbance_to_force
        num, den = disturbance_to_force(config.linear.servo_mass, ke, be)
        expected = abs(np.polyval(num, s) / np.polyval(den, s)) * 3e-3
    else:                  # both nuts, coupled: the plant's reflected mass and the drives' PIDs
        handles = build_multibody_station(config)[1]
        q = k.inverse(geom, *config.initial_pose)
        Mq, Jh = drive.reflected_mass(handles, *config.initial_pose), k.ends_jacobian_q(geom, *q)
        g = drive.design_drive_gains(handles)
        Z = Mq * s * s + np.diag(g.kd) * s + np.diag(g.kp) + np.diag(g.ki) / s + (ke + be * s) * Jh.T @ Jh
        w = np.full(2, 3e-3)
        expected = abs((ke + be * s) * (Jh @ np.linalg.solve(Z, -(ke + be * s) * Jh.T @ w) + w))[0]
    assert abs(ke + be * s) * 3e-3 > 1.5 * expected   # the servo's yield is not negligible
    assert amp == pytest.approx(expected, rel=0.02 if kind == "linear" else 0.05)


def test_monitor_flags_a_command_beyond_the_travel(geom):
    q0 = np.array(k.inverse(geom, 0.275, 0.0))
    builder, st = closed(make_station(StationConfig(kind="linear")), q0 + 0.2)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.5)
    status = st.GetOutputPort("station.status").Eval(st.GetMyContextFromRoot(sim.get_context()))[0]
    assert int(status) & Status.LIMIT


@pytest.mark.parametrize("kind", ["multibody", "linear"])
def test_ir_sensors_see_the_wall_at_rest(geom, kind):
    config = StationConfig(kind=kind, ir=IrConfig(noise_std=0.0))
    builder, st = closed(make_station(config), k.inverse(geom, *config.initial_pose))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.1)
    ir = st.GetOutputPort("ir.distance_measured").Eval(st.GetMyContextFromRoot(sim.get_context()))
    face = 0.275 + 0.05 - 30.0 / 2290.0
    expected = ir_distances(config.ir.mounts, 0.275, 0.0, (face, face))
    assert np.allclose(ir, expected, atol=2e-4)
    assert np.allclose(expected, face - (0.275 - 0.10))


def test_station_config_names_bad_keys_and_types():
    with pytest.raises(ConfigError, match=r"station\.load_cell: unknown key\(s\) \['noise'\]"):
        StationConfig.from_yaml("load_cell: {noise: 1.0}")
    with pytest.raises(ConfigError, match=r"station\.time_step: expected a number"):
        StationConfig.from_yaml("time_step: fast")
    with pytest.raises(ConfigError, match=r"station\.kind: must be one of"):
        StationConfig.from_yaml("kind: gazebo")
    with pytest.raises(ConfigError, match="malformed YAML"):
        StationConfig.from_yaml("kind: [linear\n")
    with pytest.raises(ConfigError, match="brush.preset"):
        StationConfig.from_yaml("brush: {preset: broom}")
