"""The tuner's first stage: candidates screened by the linear loop's prediction of the
Monte-Carlo, before any simulation.

For each draw, ``analysis.disturbance_response.predict_draw`` gives the force's STD and peak and
the nut speed of the scenario's wall sines and the brush's ripple (its eccentricity times the
drawn scale, at the drawn speed) with the drawn plant. On the linear station that prediction is
within 10 % of the simulated STD for the median draw (docs/montecarlo.md). What it leaves out is what makes a
run fail: a peak above the supervisor's force limit (a takeover), and a nut speed above the
supervisor's limit (the drives' rate limit; a proxy since measured to be a weak one: with the
limit raised to 0.2 or 1 m/s, most takeovers of the hardest draws remain, docs/montecarlo.md, "What bounds
the p95"). So each draw scores its predicted STD (with the drawn load-cell noise added in quadrature, a
floor the loop cannot go below) times max(1, risk), with risk the larger of
peak / (force limit - F_ref) and speed / speed limit; a case's score is the 95th percentile over
the draws, and a candidate's the worst case's score relative to the thesis-tuned gains' (the
simulated objective's form).

A draw whose loop is unstable (Routh-Hurwitz, ``montecarlo.tasks.loops_are_stable``) scores inf.
Nominally, a candidate's predicted STD on the thesis's sine scenarios with Pn must be no worse
than the scenario's own gains' (a constraint, as in the simulated stage). A candidate that fails
``robust_design.certificates`` is not scored. The search is Optuna's TPE
(seeded), asked in batches whose candidates are scored in parallel on the Dask client.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from tqdm import tqdm

from ..analysis.disturbance_response import predict_draw, predict_draws
from ..analysis.robust_design import nut_ratio
from ..config import load_dataclass
from ..control import ControllerConfig
from ..physics.brush import BRUSH_PRESETS_M
from ..physics.sensors import LoadCellConfig
from ..safety import SafetyConfig
from ..scenarios import load_scenario
from .space import NOMINAL_TOLERANCE, config_certificates, design_from_params, suggest
from .tasks import gather, loops_are_stable

SCREEN_DRAWS = 200


def scenario_lines(scenario_ref) -> tuple:
    """(the wall's sines [(amplitude m, frequency Hz)], the brush's eccentricity m or 0, F_ref)."""
    scenario = load_scenario(scenario_ref)
    walls = [(c.amplitude, c.frequency) for c in scenario.wall if c.kind == "sine"]
    return walls, BRUSH_PRESETS_M.get(scenario.brush, 0.0), scenario.force_reference


def _design(design) -> ControllerConfig:
    """A design mapping loaded (unstable gains allowed: the certificates judge them), or as given."""
    if isinstance(design, ControllerConfig):
        return design
    return load_dataclass(ControllerConfig, {**design, "allow_unstable_gains": True}, "design")


def case_score(design, mode: str, scenario_ref, draws) -> float:
    """The 95th percentile over ``draws`` of the predicted STD x max(1, risk) (module docstring);
    ``design`` a mapping or its loaded ``ControllerConfig``."""
    config = _design(design)
    walls, eccentricity, force_reference = scenario_lines(scenario_ref)
    safety = SafetyConfig(force_reference=force_reference)
    margin = safety.force_limit - force_reference
    smc = config.smc if "smc" in mode else None
    stable = loops_are_stable(draws, mode, config)   # an unstable loop's frequency response means nothing
    p = predict_draws(config.impedance_gains(), config.dob, draws, walls,
                      eccentricity * np.array([d["brush_amplitude_scale"] for d in draws], float), smc, nut_ratio())
    with np.errstate(all="ignore"):
        risk = np.maximum(p["peak"] / margin, p["speed"] / safety.max_nut_speed)
        std = np.hypot(p["std"], [d.get("load_cell_noise_std", 0.0) for d in draws])   # the noise floor
        scores = np.where(stable & np.isfinite(risk), std * np.maximum(1.0, risk), math.inf)
    return float(np.percentile(scores, 95, method="lower"))   # inf only when over 5 % are unstable


NOMINAL_DRAW = {"a0_scale_left": 1.0, "a0_scale_right": 1.0, "be_scale": 1.0, "ke_scale": 1.0,
                "brush_amplitude_scale": 1.0}


def nominal_score(design, mode: str, scenario_ref) -> float:
    """The predicted STD of a scenario with sines only (its own brush at its speed) on Pn, with
    ``design`` or, when None, the scenario's own gains."""
    scenario = load_scenario(scenario_ref)
    config = load_dataclass(ControllerConfig, {"gains": scenario.gains, **(design or {}),
                                               "allow_unstable_gains": True}, "design")
    walls, eccentricity, _ = scenario_lines(scenario)
    draw = dict(NOMINAL_DRAW, brush_rpm=scenario.brush_rpm)
    std = predict_draw(config.impedance_gains(), config.dob, draw, walls, eccentricity,
                       config.smc if "smc" in mode else None)["std"]
    return math.hypot(std, LoadCellConfig.noise_std)   # the noise floor


def sine_scenarios(names) -> list:
    """Those of ``names`` whose wall is sines only (what ``nominal_score`` can predict)."""
    walls = {n: load_scenario(n).wall for n in names}
    return [n for n in names if walls[n] and all(c.kind == "sine" for c in walls[n])]


def score_candidate(design: dict, requirements, draws: dict, modes, nominal=()) -> dict:
    """One task: {certificates, scores {(scenario, mode): case_score}, nominal {(scenario, mode):
    nominal_score} for the scenarios ``nominal``}; no scores when uncertified."""
    config = _design(design)
    cert = config_certificates(config, requirements)
    scores, nominal_scores = {}, {}
    if cert["ok"]:
        scores = {(scenario, mode): case_score(config, mode, scenario, sample)
                  for scenario, sample in draws.items() for mode in modes}
        nominal_scores = {(scenario, mode): nominal_score(design, mode, scenario) for scenario in nominal for mode in modes}
    return {"certificates": cert, "scores": scores, "nominal": nominal_scores}


def screen(client, trials: int, seed: int, requirements, draws: dict, modes, baseline: dict,
           batch: int = 8, progress: bool = True, nominal=()) -> list:
    """Search ``trials`` candidates (TPE over ``space.SPACE``); returns one record per candidate,
    {number, design, certificates, scores, nominal, nominal_excess, screen (the objective)}, best
    first (uncertified last, then those predicted worse nominally). ``nominal``: scenarios on
    which a candidate's predicted STD must be no worse than the scenario's own gains' (within
    ``space.NOMINAL_TOLERANCE``; a constraint), of which those with sine walls are used."""
    import optuna

    nominal = tuple(sine_scenarios(nominal))
    base = {(scenario, mode): case_score(baseline, mode, scenario, sample)   # the baseline need not be certified
            for scenario, sample in draws.items() for mode in modes}
    base_nominal = {(sc, m): nominal_score(None, m, sc) for sc in nominal for m in modes}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(20, trials),
                                                                   multivariate=True))
    records = []
    bar = tqdm(total=trials, desc="screen", file=sys.stderr, disable=not progress)
    while len(records) < trials:
        asked = [study.ask() for _ in range(min(batch, trials - len(records)))]
        designs = [design_from_params(suggest(t)) for t in asked]
        results = gather(client, [(score_candidate, d, requirements, draws, tuple(modes), nominal) for d in designs])
        for trial, design, res in zip(asked, designs, results):
            cert = res["certificates"]
            excess = (max((res["nominal"][k] / base_nominal[k] - 1.0 for k in base_nominal), default=0.0)
                      - NOMINAL_TOLERANCE) if cert["ok"] else 1.0   # not scored: counted as violated
            res["nominal_excess"] = float(excess) if math.isfinite(excess) else 1.0
            for key, value in {**cert["violations"], "nominal": res["nominal_excess"]}.items():   # > 0: violated
                trial.set_constraint(key, float(value))
            if cert["ok"]:
                value = max(res["scores"][k] / base[k] for k in base)
                value = value if math.isfinite(value) else 1e3
            else:
                value = 1e3 + sum(max(v, 0.0) for v in cert["violations"].values())
            study.tell(trial, value)
            records.append({"number": trial.number, "design": design, "screen": value, **res})
            bar.update(1)
    bar.close()
    return sorted(records, key=lambda r: (not r["certificates"]["ok"], r["nominal_excess"] > 0, r["screen"]))
