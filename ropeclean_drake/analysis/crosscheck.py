"""Drake ``Linearize`` of the linear station + controller against the analytic closed loop.

Two limits shape this check. The controller's Python stages (they only form E = F_ref - F and
map pad distances to nuts and back: IK then FK, the identity) are not convertible to AutoDiff;
and Drake linearises a discrete system only when its discrete state is a single group (Drake
PR #6935), which a diagram of several discrete systems is not. So the diagram here is built
from the continuous-time realisations that the stations and the controller discretise (the
linear station's servo-and-contact model, FTIC's state space, Q and Q Pn^-1), linearised by
Drake and compared with ``loops.closed_loop_from_reference``: it checks the realisations, the
wiring and the signs against the thesis's transfer functions. The discretisations are tested
against the same transfer functions elsewhere (FTIC vs C(s); the stations vs Pn).
"""

from __future__ import annotations

import math

import control
import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, Linearize, LinearSystem

from ..control.impedance import impedance_state_space
from ..model import loops
from ..station import StationConfig
from ..station.linear import force_rows, servo_contact_model


def linear_closed_loop(gains, dob=None):
    """Continuous-time diagram with input ``force_reference`` (2) and output ``force`` (2).

    ``dob``: a ``DobConfig``, or None (FTIC alone). Blocks: the linear station's servo-and-contact model (``station.linear.servo_contact_model``),
    FTIC's state space (``control.impedance.impedance_state_space``, both sides), and Q, Q Pn^-1
    as python-control realisations, all as Drake LinearSystems; E = F_ref - F by Adder and Gain.
    """


    config = StationConfig(kind="linear")
    Ac, Bc = servo_contact_model(config)
    builder = DiagramBuilder()
    plant = builder.AddSystem(LinearSystem(Ac, Bc[:, :2], force_rows(config), np.zeros((2, 2))))
    error = builder.AddSystem(Adder(2, 2))
    neg = builder.AddSystem(Gain(-1.0, 2))
    builder.Connect(plant.get_output_port(), neg.get_input_port())
    builder.Connect(neg.get_output_port(), error.get_input_port(1))
    builder.ExportInput(error.get_input_port(0), "force_reference")
    A, B, C, D = impedance_state_space(gains)
    ftic = builder.AddSystem(LinearSystem(np.kron(np.eye(2), A), np.kron(np.eye(2), B),
                                          np.kron(np.eye(2), C[:1]), np.zeros((2, 2))))
    builder.Connect(error.get_output_port(), ftic.get_input_port())
    u = ftic.get_output_port()
    if loops.dob_design(dob) is not None:
        def two(tf):
            ss = control.ss(tf)
            return LinearSystem(*(np.kron(np.eye(2), np.asarray(M)) for M in (ss.A, ss.B, ss.C, ss.D)))
        Q = builder.AddSystem(two(loops.dob_q_filter(dob)))
        QP = builder.AddSystem(two(control.minreal(loops.dob_q_filter(dob) / loops.nominal_plant(), verbose=False)))
        builder.Connect(plant.get_output_port(), QP.get_input_port())
        d_hat = builder.AddSystem(Adder(2, 2))
        minus_q = builder.AddSystem(Gain(-1.0, 2))
        builder.Connect(QP.get_output_port(), d_hat.get_input_port(0))
        builder.Connect(Q.get_output_port(), minus_q.get_input_port())
        builder.Connect(minus_q.get_output_port(), d_hat.get_input_port(1))
        minus_d = builder.AddSystem(Gain(-1.0, 2))
        builder.Connect(d_hat.get_output_port(), minus_d.get_input_port())
        u_t = builder.AddSystem(Adder(2, 2))
        builder.Connect(u, u_t.get_input_port(0))
        builder.Connect(minus_d.get_output_port(), u_t.get_input_port(1))
        builder.Connect(u_t.get_output_port(), Q.get_input_port())
        u = u_t.get_output_port()
    builder.Connect(u, plant.get_input_port())
    builder.ExportOutput(plant.get_output_port(), "force")
    return builder.Build()


def drake_response(gains, freqs_hz, dob=None):
    """F_1 / F_ref,1 of the Drake-linearised loop at ``freqs_hz`` (and the linearisation)."""

    diagram = linear_closed_loop(gains, dob)
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, np.zeros(2))
    lin = Linearize(diagram, context)
    A, B, C, D = lin.A(), lin.B(), lin.C(), lin.D()
    s = 2j * math.pi * np.asarray(freqs_hz, float)
    return np.array([(C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D)[0, 0] for x in s])
