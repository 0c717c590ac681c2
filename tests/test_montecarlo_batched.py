"""The batched engine's linear stages against the Drake systems built from the same matrices: the
linear station's plant and the DOB, over drawn contacts, plants, strokes and cut-offs, equal to the
bit."""

import numpy as np
import pytest
from pydrake.systems.primitives import AffineSystem

from ropeclean_drake.config import layered
from ropeclean_drake.control.dob import DobConfig, dob_estimator_matrices
from ropeclean_drake.montecarlo import batched
from ropeclean_drake.montecarlo.fused import compiled_stage
from ropeclean_drake.montecarlo.distributions import draw, load_distributions
from ropeclean_drake.montecarlo.tasks import run_arguments
from ropeclean_drake.physics.kinematics import Geometry
from ropeclean_drake.scenarios import load_scenario
from ropeclean_drake.station import StationConfig
from ropeclean_drake.station.linear import plant_matrices


def drake_step(matrices, period, x, u):
    """(x', y) of one draw by Drake's own AffineSystem of ``matrices``."""
    system = AffineSystem(*matrices[:6], period)
    context = system.CreateDefaultContext()
    context.SetDiscreteState(x)
    system.get_input_port().FixValue(context, u)
    return system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector(), \
        system.get_output_port().Eval(context).copy()


def assert_fused_equals_drake(per_draw, period, rng):
    A, B, f0, C, D, y0 = batched.stack(m[:6] for m in per_draw)[:6]
    x = rng.normal(0.0, 1e-3, f0.shape)
    u = rng.normal(0.0, 1e-2, (len(per_draw), B.shape[2]))
    step, output = compiled_stage(batched.Affine((A, B, f0, C, D, y0)))
    x_next, y = step(x, u), output(x, u)
    for k, matrices in enumerate(per_draw):
        theirs_x, theirs_y = drake_step(matrices, period, x[k], u[k])
        # summed in Eigen's order: Drake's values to the last bit, not only to rounding
        assert np.array_equal(x_next[k], theirs_x) and np.array_equal(y[k], theirs_y)


def test_the_linear_station_steps_every_draw_as_its_drake_system_does():
    rng = np.random.default_rng(1)
    scenario = load_scenario("sim_sine_0.4hz_30mm_brush")
    distributions = load_distributions("default")
    geom = Geometry.default()
    per_draw = []
    for index in range(8):
        _, overrides = run_arguments(scenario, draw(distributions, 21, index, scenario.brush), "linear")
        config = layered(StationConfig(kind="linear"), overrides)
        per_draw.append(plant_matrices(config, geom, exact=True))
    assert len({m[0].tobytes() for m in per_draw}) == 8          # eight different plants
    assert_fused_equals_drake(per_draw, StationConfig().control_period, rng)


def test_the_dob_steps_every_cutoff_as_its_drake_system_does():
    rng = np.random.default_rng(2)
    period = 1e-3
    per_draw = [dob_estimator_matrices(DobConfig(cutoff_hz=fc, kind=kind), period)
                for fc, kind in zip(rng.uniform(0.5, 4.0, 8), ["butterworth", "binomial"] * 4)]
    assert_fused_equals_drake(per_draw, period, rng)


def test_stacking_refuses_systems_of_different_structure():
    with pytest.raises(ValueError, match="differ in structure"):
        batched.stack([(np.eye(2),), (np.eye(3),)])
    with pytest.raises(ValueError, match="no draw"):
        batched.stack([])
