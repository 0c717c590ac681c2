"""The closed loop's response to the wall and the brush over the plant band: the force
ripple and the nut speed a design asks for, predicted before any simulation.

A displacement w of the contact toward the unit (the wall, or the brush's eccentricity, which
``brush`` models the same way) reaches the force through the yielding servo, Pd(s)
(``drive.disturbance_to_force``). With the DOB designed on Pn (u_t = (u - Q Pn^-1 F)/(1 - Q)) and
the controller C (u = C (F_ref - F)), F = P_eff u + S_dob Pd w with
P_eff = P/(1 - Q + Q P/Pn) and S_dob = (1 - Q)/(1 - Q + Q P/Pn), so

    F/w = S_dob Pd / (1 + P_eff C),    u_t/w = (F/w - Pd)/P     (the applied correction).

C is FTIC's C' (4.39) and, in the SMC mode, the SMC's switching term inside its layer: the PI
(Ks/phi) z^-1 (c + K2 z^-1/(1 - z^-1)) of ``control.smc`` (the layer is where it runs almost
always), evaluated exactly at z = e^{sT}. The loop's sampling delay (LOOP_DELAY, the SMC rule's
4.5 ms) multiplies P_eff C.

The brush spins at 100-300 rpm (1.7-5 Hz, the Monte-Carlo's range): where |F/w| peaks there on a
stiff contact with little damping, the ripple of a 3 mm eccentricity overloads the wall (the
supervisor's 2 F_ref) (measured in the Monte-Carlo, docs/montecarlo.md); where |u_t/w| w is more than the
drives' speed allows, the loop runs against the rate limit (but raising that limit leaves most
takeovers of the hardest draws: docs/montecarlo.md, "What bounds the p95"). ``band_response``
predicts, over the band's plants, the largest force ripple and nut speed of the wall's sine and
the brush's, added as if their peaks met (they do, over a run: the frequencies are incommensurate).
"""

from __future__ import annotations

import math

import control
import numpy as np

from ..model import loops, polynomials
from ..model.dob import DobConfig
from ..model.units import CONTACT_DAMPING, CONTACT_STIFFNESS
from ..physics.drive import disturbance_to_force
from ..station.config import LinearPlantConfig

LOOP_DELAY = 4.5e-3   # s: sampling, load cell and force stage (the SMC rule's, ``control.smc.SmcConfig``)
BRUSH_HZ = (100.0 / 60.0, 300.0 / 60.0)   # the thesis's 100-300 rpm


def _at(tf, s) -> np.ndarray:
    """A SISO transfer function's value at the points ``s`` (any shape), num(s) / den(s)."""
    return polynomials.evaluate(tf.num[0][0], s) / polynomials.evaluate(tf.den[0][0], s)


def controller_response(gains, s, smc=None, period: float = 1e-3) -> np.ndarray:
    """C(s) at the points ``s``: FTIC's C' = -C of (4.39), plus the SMC's in-layer PI when ``smc``
    (an ``SmcConfig``) is given."""
    C = -_at(loops.impedance_controller(gains), s)
    if smc is not None and smc.layer > 0:
        zi = np.exp(-s * period)   # z^-1
        C = C + smc.switching_gain / smc.layer * zi * (smc.c + smc.sliding_k2(period) * zi / (1 - zi))
    return C


def _wall_push_to_force(ke_scale=1.0, be_scale=1.0, servo_mass: float | None = None):
    """(num, den) of Pd(s), the force of a wall push w through the yielding servo
    (``drive.disturbance_to_force``), for the contact of ``ke_scale`` and ``be_scale`` (floats, or
    arrays of draws: rows)."""
    ke = np.asarray(ke_scale, float) * CONTACT_STIFFNESS   # ContactConfig.scaled's contact
    be = np.asarray(be_scale, float) * CONTACT_DAMPING
    return disturbance_to_force(LinearPlantConfig.servo_mass if servo_mass is None else servo_mass, ke, be)


def wall_response(gains, dob: DobConfig, plant_scales, freqs_hz, smc=None,
                  servo_mass: float | None = None, delay: float = LOOP_DELAY,
                  disturbance: str = "wall-push") -> tuple:
    """(F/w in N/m, u_t/w in m/m) at ``freqs_hz`` for the plant of ``plant_scales`` (a0, b1 or be,
    ke scales, ``model.loops.plant_in_band``), the DOB ``dob`` (None: FTIC alone) and the controller
    of ``controller_response`` (module docstring). ``disturbance`` (``ContactConfig.disturbance``):
    ``wall-push``, w through the yielding servo, Pd; ``plant-input``, the thesis's model, Pd = P
    (F = P (u_t + w), Eq. 4.18-4.21). For N draws at once, the scales are arrays (N,) and
    ``freqs_hz`` (N, L) or (L,): the responses are (N, L)."""
    a0s, bes, kes = plant_scales
    many = np.ndim(a0s) > 0
    freqs = np.asarray(freqs_hz, float)
    s = 2j * math.pi * (freqs if not many or freqs.ndim == 2 else np.broadcast_to(freqs, (np.size(a0s), freqs.size)))
    Np, Dp = loops.plant_rows(a0s, bes, kes)
    if not many:
        Np, Dp = Np[0], Dp[0]
    P = polynomials.evaluate(Np, s) / polynomials.evaluate(Dp, s)
    Pn = _at(loops.nominal_plant(), s)
    Q = _at(loops.dob_q_filter(dob), s) if dob is not None else np.zeros_like(s)
    if disturbance == "plant-input":
        Pd = P
    elif disturbance == "wall-push":
        num, den = _wall_push_to_force(kes, bes, servo_mass)
        Pd = polynomials.evaluate(num, s) / polynomials.evaluate(den, s)
    else:
        raise ValueError(f"disturbance must be 'wall-push' or 'plant-input', got {disturbance!r}")
    inner = loops.dob_inner_loop(Q, P, Pn)
    loop = P / inner * controller_response(gains, s, smc) * np.exp(-s * delay)
    force = (1 - Q) / inner * Pd / (1 + loop)
    return force, (force - Pd) / P


def band_response(gains, dob: DobConfig, plants, smc=None, walls=((0.03, 0.4),),
                  eccentricity: float = 0.0, brush_hz=BRUSH_HZ, nut_ratio: float = 1.0, points: int = 41) -> dict:
    """The worst over ``plants`` [(a0, b1, ke scales)] of the force ripple (N, peak) and nut speed
    (m/s) of the wall's sines ``walls`` [(amplitude m, frequency Hz)] plus the brush's
    ``eccentricity`` (m) at the worst frequency of ``brush_hz``, peaks added; the speed at the pad
    times ``nut_ratio`` (the largest row sum of dq/dh). Also which plant is the worst."""
    f_brush = np.linspace(*brush_hz, points)
    worst = {"force": 0.0, "speed": 0.0, "force_plant": None, "speed_plant": None}
    for plant in plants:
        force = speed = 0.0
        for amplitude, f in walls:
            F, u = wall_response(gains, dob, plant, [f], smc)
            force += abs(F[0]) * amplitude
            speed += 2 * math.pi * f * abs(u[0]) * amplitude
        if eccentricity > 0:
            F, u = wall_response(gains, dob, plant, f_brush, smc)
            force += float(np.max(np.abs(F))) * eccentricity
            speed += float(np.max(2 * math.pi * f_brush * np.abs(u))) * eccentricity
        speed *= nut_ratio
        if force > worst["force"]:
            worst.update(force=force, force_plant=tuple(plant))
        if speed > worst["speed"]:
            worst.update(speed=speed, speed_plant=tuple(plant))
    return worst


def predict_draws(gains, dob: DobConfig, draws, walls, eccentricities, smc=None,
                  nut_ratio: float = 1.0) -> dict:
    """Monte-Carlo draws (``montecarlo.distributions.draw``: their a0, be and ke scales, brush
    speed) predicted by the linear loop, all at once: per draw (arrays), the force's STD and peak
    deviation (N) and the nut speed (m/s) of the wall's sines ``walls`` [(amplitude m, frequency
    Hz)] and the brush's sine of ``eccentricities`` (m per draw; 0: no brush) at the drawn speed,
    on the worse side."""
    eccentricities = np.asarray(eccentricities, float)
    N = len(draws)
    amplitude = np.column_stack([np.full(N, a) for a, _ in walls] + [eccentricities])     # (N, L)
    freqs = np.column_stack([np.full(N, f) for _, f in walls] + [[d.get("brush_rpm", 0.0) / 60.0 for d in draws]])
    be, ke = (np.array([d[k] for d in draws], float) for k in ("be_scale", "ke_scale"))
    out = {"std": np.zeros(N), "peak": np.zeros(N), "speed": np.zeros(N)}
    brush = eccentricities > 0
    with np.errstate(all="ignore"):   # an unstable draw's response means nothing, and reads inf or NaN
        for side in ("left", "right"):
            F, u = wall_response(gains, dob, (np.array([d[f"a0_scale_{side}"] for d in draws], float), be, ke), freqs, smc)
            amp = np.abs(F) * amplitude
            speed = 2 * math.pi * freqs * np.abs(u) * amplitude * nut_ratio
            amp[:, -1], speed[:, -1] = np.where(brush, amp[:, -1], 0.0), np.where(brush, speed[:, -1], 0.0)
            out = {"std": np.maximum(out["std"], np.sqrt(np.sum(amp ** 2, axis=1) / 2)),
                   "peak": np.maximum(out["peak"], amp.sum(axis=1)), "speed": np.maximum(out["speed"], speed.sum(axis=1))}
    return out


def predict_draw(gains, dob: DobConfig, draw: dict, walls, eccentricity: float, smc=None,
                 nut_ratio: float = 1.0) -> dict:
    """``predict_draws`` of one draw: {std, peak, speed} as floats."""
    return {k: float(v[0]) for k, v in predict_draws(gains, dob, [draw], walls, [eccentricity], smc, nut_ratio).items()}


def wall_to_force(gains, dob: DobConfig | None = None, delay: float = LOOP_DELAY,
                  pade_order: int = 5):
    """F/w of the nominal loop (P = Pn, FTIC; the DOB ``dob`` when given) as a transfer function:
    (1 - Q) Pd / (1 + Pn C e^{-s delay}), the module docstring's F/w at P = Pn (the inner loop is 1),
    the delay as a Pade approximant. Improper by one (the contact's damping passes w's rate)."""
    Pd = control.tf(*_wall_push_to_force())
    lag = control.tf(*control.pade(delay, pade_order)) if delay > 0 else 1
    sensitivity = 1 - loops.dob_q_filter(dob) if loops.dob_design(dob) is not None else 1
    return control.minreal(sensitivity * Pd / (1 + loops.nominal_plant() * -loops.impedance_controller(gains) * lag),
                           verbose=False)


def wall_force_response(gains, t, w, dob: DobConfig | None = None,
                        delay: float = LOOP_DELAY) -> np.ndarray:
    """The force's deviation (N) over times ``t`` (s) for a wall displacement ``w`` (m, toward the
    unit, from rest) in the nominal loop of ``wall_to_force``: (F/w)/s driven by w's rate."""
    t, w = np.asarray(t, float), np.asarray(w, float)
    rate_to_force = control.minreal(wall_to_force(gains, dob, delay) / control.tf("s"), verbose=False)
    return control.forced_response(rate_to_force, t, np.gradient(w, t)).outputs
