"""What a Chapter 5 sine cell can be under the thesis's own model, over what the thesis leaves free:
a certificate, not a fit.

Under the thesis's disturbance model (Eq. 4.18-4.21, Fig. 4.20; ``ContactConfig.disturbance:
plant-input``) a wall sine w = A sin(2 pi f t) at the plant's input reaches the force through
F/w = (1 - Q) P / (1 - Q + Q P/Pn + P C') (``disturbance_response.wall_response``; Q = 0 for FTIC
alone), and in steady state the force's max-min is 2 A |F/w(j 2 pi f)|. The thesis leaves the wall's
stiffness and damping free (the plant P = (b1 s + b0)/(s^2 + a1 s + a0) with b0 = ke a0, b1 = be a0,
and a0 within its +-2 % band), so ``sine_cell_bound`` takes the supremum of that max-min over the
ones whose loop is stable:
no wall the text allows gives a larger steady force error. For FTIC a stiff wall drives it to
2 A / |C'(j 2 pi f)| (P C' >> 1), the error the impedance law itself asks for.
"""

from __future__ import annotations

import math

import control

import numpy as np

from ..model import loops
from ..model.dob import DobConfig
from .disturbance_response import wall_response

KE_SCALES = np.geomspace(1e-2, 1e3, 121)   # the wall's stiffness, x the identified 2.29 N/mm
BE_SCALES = np.linspace(0.0, 2.0, 11)      # its damping within the band of b1 (+-100 %)
A0_SCALES = (0.98, 1.0, 1.02)              # the servo's a0 within its band


def sine_cell_bound(gains, dob: DobConfig | None, amplitude: float, frequency: float, delay: float = 0.0,
                    ke_scales=KE_SCALES, be_scales=BE_SCALES, a0_scales=A0_SCALES) -> dict:
    """The steady-state force max-min (N) of a wall sine of ``amplitude`` (m) and ``frequency`` (Hz)
    under the thesis's model (module docstring): ``sup`` over the walls of ``ke_scales`` x
    ``be_scales`` x ``a0_scales`` whose loop is stable (Routh-Hurwitz, delay-free; ``unstable`` counts
    the others, which have no steady state) and where it is (``at``: a0, be, ke scales), ``nominal`` (Pn), and
    for FTIC (``dob`` None) ``stiff_limit`` = 2 A / |C'(j 2 pi f)|. ``delay`` (s) is the loop's
    sampling delay (0: the thesis's continuous loop)."""
    if not (amplitude > 0 and frequency > 0):
        raise ValueError(f"a sine cell needs a positive amplitude and frequency, got {amplitude}, {frequency}")

    def max_min(scales) -> float:
        F, _ = wall_response(gains, dob, scales, [frequency], delay=delay, disturbance="plant-input")
        return 2.0 * amplitude * float(abs(F[0]))

    walls = [(a0, be, ke) for a0 in a0_scales for be in be_scales for ke in ke_scales]
    stable = [w for w in walls if loops.loop_stable(gains, loops.plant_in_band(*w), dob)]
    values = {w: max_min(w) for w in stable}
    at = max(values, key=values.get)
    out = {"sup": values[at], "at": at, "nominal": max_min((1.0, 1.0, 1.0)), "unstable": len(walls) - len(stable)}
    if dob is None:
        s = 2j * math.pi * frequency
        out["stiff_limit"] = 2.0 * amplitude / abs(-loops.impedance_controller(gains)(s))
    return out


PADE_ORDER = 3


def plant_input_loop(gains, dob: DobConfig | None, plant_scales=(1.0, 1.0, 1.0), delay: float = 0.0):
    """F/w of the thesis's model (Eq. 4.18-4.21, Fig. 4.20) as one transfer function: the wall w at
    the input of the plant P of ``plant_scales`` (a0, b1, ke scales), FTIC's C' (4.39), the DOB
    ``dob`` designed on Pn (None: FTIC alone) and the loop's ``delay`` (s, a Pade approximant):

        F/w = (1 - Q) P / (1 - Q + Q P/Pn + P C' e^{-s delay}),

    multiplied out over the polynomials (no cancellation), so that every wall gives the same order."""
    P, Pn = loops.plant_in_band(*plant_scales), loops.nominal_plant()
    C = -loops.impedance_controller(gains)
    Q = loops.dob_q_filter(dob) if dob is not None else control.tf([0.0], [1.0])
    lag = control.tf(*control.pade(delay, PADE_ORDER)) if delay > 0 else control.tf([1.0], [1.0])
    (nq, dq), (np_, dp), (nn, dn), (nc, dc), (nd, dd) = (
        (np.ravel(g.num[0][0]), np.ravel(g.den[0][0])) for g in (Q, P, Pn, C, lag))
    mul = np.polymul
    num = mul(mul(mul(np.polysub(dq, nq) if dob is not None else dq, np_), mul(nn, dc)), dd)
    inner = np.polyadd(mul(mul(np.polysub(dq, nq), dp), nn), mul(mul(nq, np_), dn)) if dob is not None \
        else mul(mul(dq, dp), nn)
    den = np.polyadd(mul(mul(inner, dc), dd), mul(mul(mul(np_, nc), nd), mul(dq, nn)))
    return control.tf(num, den)


def cell_force(loop, t, w) -> np.ndarray:
    """The force's deviation (N) of ``loop`` (``plant_input_loop``) over times ``t`` (s, evenly
    spaced) for the wall ``w`` (m, at the plant's input, from rest)."""
    return np.asarray(control.forced_response(loop, np.asarray(t, float), np.asarray(w, float)).outputs)
