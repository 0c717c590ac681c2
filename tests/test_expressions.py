"""The laws evaluated for many draws at once (``expressions.vectorized`` in numpy, and
``montecarlo.compiled`` as a compiled loop) equal the C++ systems Drake builds from the same
expressions, draw by draw and to the bit: the foundation of a batched engine that writes no law
twice."""

import numpy as np
import pytest
from pydrake import symbolic

from ropeclean_drake.control.builder import ControllerConfig, control_law, position_laws
from ropeclean_drake.expressions import vectorized
from ropeclean_drake.model.gains import PRESETS
from ropeclean_drake.physics.kinematics import Geometry
from pydrake.systems.primitives import SymbolicVectorSystem


def drake_outputs(inputs, outputs, values):
    """Each row of ``values`` through Drake's own SymbolicVectorSystem of the law."""
    system = SymbolicVectorSystem(input=inputs, output=outputs)
    context = system.CreateDefaultContext()
    rows = []
    for row in values:
        system.get_input_port().FixValue(context, row)
        rows.append(system.get_output_port().Eval(context).copy())
    return np.array(rows)


def random_inputs(inputs, n, rng, centre=None):
    """Inputs around a working point (``centre``), spread enough to cross the laws' branches."""
    centre = np.zeros(len(inputs)) if centre is None else centre
    return centre + rng.normal(0.0, 1.0, (n, len(inputs))) * np.maximum(np.abs(centre) * 0.2, 0.01)


def numpy_law(outputs, inputs):
    law = vectorized(outputs, inputs)
    return lambda values: np.array(np.broadcast_arrays(*law(*values.T), values[:, 0])[:-1]).T


def compiled_law(outputs, inputs):
    from ropeclean_drake.montecarlo.fused import compiled_law
    return compiled_law(outputs, inputs)


@pytest.mark.parametrize("engine", [numpy_law, compiled_law])
@pytest.mark.parametrize("mode", ["ftic", "ftic+dob", "ftic+dob+smc"])
def test_the_vectorized_laws_equal_drakes_systems_draw_by_draw(mode, engine):
    rng = np.random.default_rng(0)
    config = ControllerConfig(mode=mode)
    geom = Geometry.default()
    inputs, outputs, _ = control_law(config, PRESETS["thesis-tuned"])
    centre = np.zeros(len(inputs))
    centre[0:4] = 30.0     # the force reference and measured, N
    centre[5:7] = 30.0     # the operating point's force
    laws = [("control law", inputs, outputs, centre)]
    pose = np.array([0.275, 0.0, 0.275, 0.0])    # the working pose: mid-stroke (x1, x2 of each side)
    for name, (law_inputs, law_outputs) in zip(("clamped pose", "inverse kinematics", "position output"),
                                               position_laws(config, geom, "dob" in mode)):
        around = np.zeros(len(law_inputs))
        if name == "clamped pose":                   # [dh, (d_hat,) operating point pose]
            around[-4:] = pose
        laws.append((name, law_inputs, law_outputs, around))
    for name, law_inputs, law_outputs, centre in laws:
        values = random_inputs(law_inputs, 64, rng, centre)
        ours = engine(law_outputs, law_inputs)(values)
        theirs = drake_outputs(law_inputs, law_outputs, values)
        both = np.isfinite(theirs)
        assert np.array_equal(both, np.isfinite(ours)), name
        assert np.array_equal(ours[both], theirs[both]), name   # Drake's order of evaluation: to the bit


def test_a_law_vectorizes_its_branches_and_refuses_what_it_cannot_write():
    x, y = symbolic.Variable("x"), symbolic.Variable("y")
    law = vectorized([symbolic.if_then_else(x < y, symbolic.min(x, 2 * y) + abs(x), symbolic.max(x, y) * 3 - x / y),
                      symbolic.sin(x) * symbolic.pow(y, 2), 5.0 + 0 * x], [x, y])
    xs, ys = np.array([1.0, 3.0, -2.0]), np.array([2.0, 1.0, -1.0])
    first, second, third = law(xs, ys)
    assert np.allclose(first, np.where(xs < ys, np.minimum(xs, 2 * ys) + np.abs(xs), np.maximum(xs, ys) * 3 - xs / ys))
    assert np.allclose(second, np.sin(xs) * ys ** 2) and np.allclose(third, 5.0)
    with pytest.raises(ValueError, match="no numpy form"):
        vectorized([symbolic.cosh(x)], [x])
