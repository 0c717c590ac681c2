"""What a closed loop may spend beyond its station for the speed targets, measured.

The cheapest loop that closes the force loop around a station: the force error and a linearised
inverse kinematics as two stateless C++ ``AffineSystem``s, FTIC's linear law as one discrete C++
``LinearSystem`` with a ``ZeroOrderHold`` on its output (the controller's output is a state, as in
the project's controller; the linear station feeds its command through to its force): no limits,
no anti-windup, no DOB or SMC, no logs. Each loop runs against its
reference in the same run (interleaved): the multibody loop against its replay floor (the bare
plant and drive servo fed the same run's nut commands and wall actuation, ``replay_floor``), the
linear one against one AffineSystem. The budget is what the controller may cost beyond the cheapest
loop, per 1 kHz step, for the loop to reach the target ratio; the project's controller costs what
the last column says (the full loop of ``run_scenario``, logs included, against the cheapest).
"""

import argparse

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource, ZeroOrderHold

from ropeclean_drake.physics import kinematics
from ropeclean_drake.control.impedance import ftic_system
from ropeclean_drake.physics.disturbances import add_disturbance_source
from ropeclean_drake.model.gains import ImpedanceGains
from ropeclean_drake.scenarios import load_scenario, scenario_loop
from ropeclean_drake.station import StationConfig, make_station
from speed_common import affine_reference, plant_inputs, realtime_factors, replay_floor

SCENARIO = "sim_sine_0.4hz_30mm"
TARGETS = {"multibody": 0.7, "linear": 0.1}


def cheapest_loop(plant: str):
    """(Diagram, station, station config) of the cheapest closed loop on ``plant`` for ``SCENARIO``."""
    scenario = load_scenario(SCENARIO)
    config = StationConfig(kind=plant)
    config.initial_force, config.noise_horizon = scenario.force_reference, scenario.duration + 1.0
    geom = config.load_geometry()
    q0 = np.array(kinematics.inverse(geom, *config.initial_pose))
    jacobian = np.linalg.inv(kinematics.ends_jacobian_q(geom, *q0, pose=config.initial_pose))   # dq/dh at q0
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(config))
    error = builder.AddSystem(AffineSystem(D=-np.eye(2), y0=np.full(2, scenario.force_reference)))
    ftic = builder.AddSystem(ftic_system(ImpedanceGains.load(scenario.gains), config.control_period))
    select = np.zeros((2, 6))
    select[:, 0:2] = jacobian                     # FTIC's output rows 0-1 are dh
    ik = builder.AddSystem(AffineSystem(D=select, y0=q0))
    builder.Connect(station.GetOutputPort("load_cell.force_measured"), error.get_input_port())
    builder.Connect(error.get_output_port(), ftic.get_input_port())
    hold = builder.AddSystem(ZeroOrderHold(config.control_period, 6))    # starts at 0: dh = 0, the nuts at q0
    builder.Connect(ftic.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), ik.get_input_port())
    builder.Connect(ik.get_output_port(), station.GetInputPort("ball_screw.position_command"))
    wall = add_disturbance_source(builder, scenario.disturbance, scenario.duration, config.control_period)
    builder.Connect(wall, station.GetInputPort("sim.wall_offset"))
    builder.Connect(builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(),
                    station.GetInputPort("brush.speed_command"))
    return builder.Build(), station, config


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3, help="interleaved timed runs of each diagram (best kept)")
    args = parser.parse_args()
    duration = load_scenario(SCENARIO).duration
    print(f"{'station':10s} {'reference':>10s} {'cheapest':>9s} {'ratio':>6s} {'budget':>12s}   "
          f"{'mode':13s} {'loop':>6s} {'ratio':>6s} {'controller':>11s}   (x real time; us per 1 kHz step)")
    for plant, target in TARGETS.items():
        cheap, station, config = cheapest_loop(plant)
        reference = (replay_floor(config, *plant_inputs(cheap, station, duration)) if plant == "multibody"
                     else affine_reference())
        loops = {mode: scenario_loop(SCENARIO, mode, plant).diagram for mode in ("ftic", "ftic+dob", "ftic+dob+smc")}
        # all interleaved; the affine reference runs 20x longer than the loops, so that its time is measurable
        rts = realtime_factors([reference, cheap] + list(loops.values()),
                               [duration * (20 if plant == "linear" else 1)] + [duration] * (1 + len(loops)), args.repeats)
        ref_rt, cheap_rt, loop_rts = rts[0], rts[1], dict(zip(loops, rts[2:]))
        budget = 1e3 / (target * ref_rt) - 1e3 / cheap_rt
        for i, (mode, rt) in enumerate(loop_rts.items()):
            head = (f"{plant:10s} {ref_rt:10.1f} {cheap_rt:9.1f} {cheap_rt / ref_rt:6.2f} {budget:8.1f} us"
                    if i == 0 else " " * 43)
            print(f"{head}   {mode:13s} {rt:6.1f} {rt / ref_rt:6.3f} {1e3 / rt - 1e3 / cheap_rt:8.1f} us   "
                  f"target {target}")


if __name__ == "__main__":
    main()
