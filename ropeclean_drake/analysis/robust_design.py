"""Certificates of a controller design over the plant band, checked analytically before
any simulation: what ``ropeclean tune`` requires of every candidate and ``ropeclean analyse
--gains`` prints.

- Lambda(s) of (4.14) Hurwitz at every contact stiffness of the range (7 points, log-spaced);
- the loop with every plant of the band (a0, b1 and ke at their ends and middle: 27 plants,
  ``model.loops.plant_in_band``) stable with the DOB designed on Pn (``loop_polynomial``), with gain
  margin >= 6 dB and phase margin >= 45 deg, read on L = P_eff C' where P_eff = P / (1 - Q + Q P/Pn)
  is the plant the FTIC sees through the DOB (P_eff = Pn when P = Pn);
- ||W2 T'||_inf < 1 away from DC, Eq. (4.46) (``robust_stability``);
- the nut speed the loop asks for on the tuning scenarios' walls within the drives' limit: for a
  wall sine A sin(w t) the correction is T'(jw) (Pd/Pn)(jw) A, where Pd is the wall-to-force
  transfer of the yielding servo (``drive.disturbance_to_force``) and T' the whole loop's
  complementary function (4.45); the nut speed is w |...| A times the largest row sum of dq/dh at
  the initial pose.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..model import band, loops, thesis
from ..model.dob import DobConfig
from ..model.units import CONTACT_STIFFNESS
from ..physics import kinematics
from ..safety import SafetyConfig
from ..station.config import LinearPlantConfig
from .disturbance_response import wall_response


@dataclasses.dataclass(frozen=True)
class Requirements:
    """What every certified design meets; the defaults are the band of the default Monte-Carlo
    distributions (``covering(load_distributions("default"))``, tested): a0 of (4.23), ke 0.5-1.6 x
    2.29 N/mm and b1 0.1-2 x of the contact table."""

    gain_margin_db: float = 6.0
    phase_margin_deg: float = 45.0
    wt_max: float = 1.0
    max_nut_speed: float = SafetyConfig.max_nut_speed   # m/s: the controller's under the supervisor (``scenarios.runner``)
    ke_scale: tuple[float, float] = (0.5, 1.6)
    a0_scale: tuple[float, float] = (1.0 - thesis.PN_BAND["a0"], 1.0 + thesis.PN_BAND["a0"])
    b1_scale: tuple[float, float] = (0.1, 1.0 + thesis.PN_BAND["b1"])   # the Monte-Carlo's lower end

    @classmethod
    def covering(cls, distributions) -> "Requirements":
        """The band a Monte-Carlo over ``distributions`` draws from: its a0 range and the ends of
        its contact table's ke and be ranges (b1 = be a0); the margins are the defaults."""
        ranges = [r for brushes in distributions.contact.values() for r in brushes.values()]
        return cls(ke_scale=(min(r.ke_scale[0] for r in ranges), max(r.ke_scale[1] for r in ranges)),
                   a0_scale=tuple(distributions.a0_scale),
                   b1_scale=(min(r.be_scale[0] for r in ranges), max(r.be_scale[1] for r in ranges)))


def band_plants(req: Requirements, transfer_functions: bool = True) -> list:
    """[(a0_scale, b1_scale, ke_scale, P)]: the band's ends and middle in each of a0, b1, ke (P
    None unless ``transfer_functions``)."""
    def three(lo, hi, log=True):   # the ends and the (geometric, for the log-drawn ones) middle
        return (lo, math.sqrt(lo * hi) if log else 0.5 * (lo + hi), hi)
    return [(a, b, k, loops.plant_in_band(a, b, k) if transfer_functions else None) for a in three(*req.a0_scale, log=False)
            for b in three(*req.b1_scale) for k in three(*req.ke_scale)]


@functools.lru_cache(maxsize=16)
def nut_ratio(initial_pose=(0.275, 0.0)) -> float:
    """The largest row sum of |dq/dh| at ``initial_pose``: nut speed per pad speed, worst case."""
    geom = kinematics.Geometry.default()
    q0 = kinematics.inverse(geom, *initial_pose)
    dq_dh = np.linalg.inv(kinematics.ends_jacobian_q(geom, *q0, pose=initial_pose))
    return float(np.max(np.sum(np.abs(dq_dh), axis=1)))


def nut_speed(gains, dob: DobConfig, walls, initial_pose=(0.275, 0.0),
              servo_mass: float = LinearPlantConfig.servo_mass) -> float:
    """Peak nut speed (m/s) the loop asks for on ``walls`` [(amplitude m, frequency Hz)] (module
    docstring), with the nominal plant: the applied correction of
    ``disturbance_response.wall_response`` with P = Pn and no delay, which is T'(jw) (Pd/Pn)(jw)."""
    _, u = wall_response(gains, dob, (1.0, 1.0, 1.0), [f for _, f in walls], servo_mass=servo_mass, delay=0.0)
    peak = max((2 * math.pi * f * a * abs(v) for (a, f), v in zip(walls, u)), default=0.0)
    return peak * nut_ratio(initial_pose)


def certificates(gains, dob: DobConfig, walls=((0.03, 0.4), (0.03, 0.1)),
                 req: Requirements = Requirements()) -> dict:
    """Every certificate of the module docstring, each with its value, and ``violations`` (value
    past its limit, > 0 where violated: the tuner's constraints) and ``ok``."""
    ke_values = np.geomspace(*req.ke_scale, 7) * CONTACT_STIFFNESS
    lam_ok = all(loops.check_gains(gains, ke)["stable"] for ke in ke_values)
    Np, Dp = loops.plant_rows(*np.array([p[:3] for p in band_plants(req, transfer_functions=False)]).T)
    stable = band.loops_stable(gains, Np, Dp, dob)
    unstable = int(np.sum(~stable))
    gm_db = pm = math.inf
    if stable.any():
        m = band.margins(*loops.open_loop_rows(gains, Np[stable], Dp[stable], dob))
        with np.errstate(divide="ignore"):
            g = m["gain_margin"]
            gm_db = float(np.min(np.where(g > 0, 20 * np.log10(np.where(g > 0, g, 1.0)), -math.inf)))
            p = m["phase_margin_deg"]
            pm = float(np.min(np.where(np.isnan(p), -math.inf, p)))
    wt = loops.robustness_at(gains, dob)["WT_away"]
    speed = nut_speed(gains, dob, walls)
    violations = {"lambda_unstable": 0.0 if lam_ok else 1.0, "band_unstable": float(unstable),
                  "gain_margin": req.gain_margin_db - gm_db if unstable == 0 else 1.0,
                  "phase_margin": req.phase_margin_deg - pm if unstable == 0 else 1.0,
                  "wt": wt - req.wt_max, "nut_speed": speed - req.max_nut_speed}
    violations = {k: (v if math.isfinite(v) else 1e3) for k, v in violations.items()}
    return {"lambda_hurwitz": lam_ok, "band_plants": len(Np), "band_unstable": unstable,
            "min_gain_margin_db": gm_db, "min_phase_margin_deg": pm, "wt_inf": wt, "nut_speed": speed,
            "violations": violations, "ok": all(v <= 0 for v in violations.values())}
