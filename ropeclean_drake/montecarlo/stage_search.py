"""The tuner's second phase: the brush stage of a design (``control.brush_schedule``),
that is above which commanded brush speed, and with which Q cut-off and SMC boundary layer, the
design hands over.

Simulated, not screened. The screen's linear prediction stays inside the SMC's layer, so it does not
see the switching cycle that a faster brush drives on a stiff wall. It rates a wider layer worse
(draw 180 of seed 21: predicted peak 5.3 N -> 18.7 N), while the simulation takes over less (docs/montecarlo.md).
A stage has three numbers, so each candidate is simulated directly, under the supervisor, on the
brushed tuning scenarios in both DOB modes.

The sample is stratified by ``sample.brush_severity``, so that it sees the tail where the takeovers
are without over-weighting it:
- the top stratum is the ``stress`` harshest draws of a pool of ``pool`` (their share of the
  population is stress / pool);
- the rest of the population is represented by ``draws`` random draws below that stratum's
  threshold.

A case's score is the weighted median and 95th percentile of the STD over the sample
(``weighted_percentile``), ``CaseScore``. Over 1000 draws, the p95 is set by whether more than 5 %
of the draws are taken over: 9 % for the design without its stage, 2.5 % with the hand-chosen one
(docs/montecarlo.md). A plain percentile of a sample built to over-weight the tail would measure only the stress
draws. The objective is the mean over the cases (the DOB modes) of (p50 + p95) / 2 divided by the
thesis-tuned gains' p95 on the same sample:
- The mean over the modes, not phase 1's worst case: the speed and the cut-off act on both modes,
  the layer only on the SMC's, so a worst-case objective leaves the layer free whenever the DOB's
  case is the worse. The first search did just that (a 50 N layer, docs/montecarlo.md).
- The median beside the p95: the top stratum carries 6 % of the weight, so the weighted p95 falls
  at the stratum's edge and sees little of the bulk of the draws above the stage's speed, where a
  wider layer costs (the SMC's median over 1000 linear draws: 7.9 N with a 50 N layer against 6.5 N
  with 12 N). Resampling those 1000 draws as the search samples them, the objective ranks the
  12 N stage first in 77 % of 400 samples, the p95 alone in 72 % (docs/montecarlo.md).

The best ``verify_top`` by the objective are then scored again on ``verify_plant`` (the multibody
station) on the same sample, and the one whose worse objective of the two stations is the lowest is
chosen: the p95 line is asked on both. There the objective keeps the search's scale, the thesis-tuned
gains' p95 on the search's station (they are not run again). On the linear station the stages of the last two searches
and the hand-chosen one tied within 3 %; on 200 multibody draws they differed by 7.5 points of the
30 % line. And the multibody sample alone would choose a stage that is bad on the linear one (above
228 rpm: objective 0.140 there, 0.327 on the linear station, against 0.145 and 0.142 for the
hand-chosen stage; docs/montecarlo.md). The base design's own stage, if it has one inside the
searched ranges, is the first candidate (Optuna's ``enqueue_trial``), so the search replaces it
only with a stage that scores better.

A candidate changes only the draws above its speed. The others run as the base design runs them,
so the base's rows are reused and only the draws above are simulated. The speed is searched from
the fastest brush of any thesis scenario (100 rpm; "above" is strict), so no thesis scenario sees a
stage, and the base design's nominal verification stands. The cut-off and the layer's slope
(Ks c / phi, with the base's switching gain) are searched over ``space.SPACE``. A candidate whose
stage fails the certificates over the band is not simulated; its violations are the TPE's
constraints. The design without a stage is always a candidate: if nothing beats it, no stage is
written.
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from ..analysis.robust_design import Requirements
from ..config import ConfigError, load_dataclass
from ..control import ControllerConfig
from ..control.designs import controller_overrides
from ..scenarios import load_scenario
from .distributions import load_distributions
from .sample import (
    BASELINE,
    STRESS,
    TUNE_MODES,
    TUNE_SCENARIOS,
    brush_severity,
    scenario_draws,
    stress_draws,
    supervised_calls,
    thesis_scenarios,
)
from .screen import SCREEN_DRAWS
from .space import SPACE, config_certificates
from .tasks import gather_draws

STAGE_TRIALS = 20
STAGE_DRAWS = 32
TOP_RPM = 250.0   # a stage above it would act on a sixth of the drawn speeds (100-300 rpm) at most


def weighted_percentile(values, weights, q: float) -> float:
    """numpy's weighted percentile (``method="inverted_cdf"``, the only one numpy weights): the
    smallest value whose cumulative weight reaches q % of the total. A NaN (a run that gave no
    number) counts as inf, so it is reached only where the weights put it."""
    values, weights = np.asarray(values, float), np.asarray(weights, float)
    if values.shape != weights.shape or values.size == 0 or np.any(weights < 0) or weights.sum() <= 0:
        raise ValueError("weighted_percentile: need as many weights >= 0 as values, and a positive total")
    return float(np.percentile(np.where(np.isnan(values), np.inf, values), q, weights=weights,
                               method="inverted_cdf"))


def stratum_weights(top: int, rest: int, pool: int) -> list:
    """The weights of ``top`` draws of the top stratum (the harshest of a pool of ``pool``, each
    1 / pool of the population) followed by ``rest`` draws sharing the remaining 1 - top / pool."""
    return [1.0 / pool] * top + [(1.0 - top / pool) / rest] * rest


def stratified_sample(dist, seed: int, draws: int, stress: int, pool: int, scenarios) -> dict:
    """{scenario: (draws, weights)}: the ``stress`` harshest of a pool of ``pool`` draws (seed + 1,
    the screen's pool), weight 1 / pool each, and ``draws`` random draws (seed + 2) below their
    threshold, sharing 1 - stress / pool (module docstring). A random draw at or above the threshold
    belongs to the top stratum and is dropped."""
    tails = stress_draws(scenario_draws(dist, seed + 1, pool, scenarios), stress)
    out = {}
    for scenario in scenarios:
        brushed = load_scenario(scenario).brush != "none"
        top = tails[scenario]
        threshold = min((brush_severity(d, brushed) for d in top), default=math.inf)
        drawn = scenario_draws(dist, seed + 2, draws, [scenario])[scenario]
        rest = [d for d in drawn if brush_severity(d, brushed) < threshold]
        if not rest:
            raise ConfigError(f"stage search: none of the {draws} random draws of {scenario} lies below the stress "
                              "stratum; raise the draws")
        weights = stratum_weights(len(top), len(rest), pool)
        out[scenario] = (top + rest, weights)
    return out


class CaseScore(NamedTuple):
    """One case's score over a weighted sample: the weighted p95 and median STD (N), the takeovers."""
    p95: float
    p50: float
    took_over: int


def case_scores(rows, sample: dict) -> dict:
    """{(scenario, mode): CaseScore} of ``rows`` (in ``supervised_calls``' order over ``sample``); a
    failed run counts as inf."""
    out, k = {}, 0
    for scenario, (draws, weights) in sample.items():
        for mode in TUNE_MODES:
            mine = rows[k:k + len(draws)]
            k += len(draws)
            stds = [r["std"] if not r["error"] else math.inf for r in mine]
            out[(scenario, mode)] = CaseScore(weighted_percentile(stds, weights, 95),
                                              weighted_percentile(stds, weights, 50),
                                              sum(r["took_over"] is True for r in mine))
    return out


def objective(scores: dict, baseline: dict) -> float:
    """The mean over the cases of (p50 + p95) / 2 relative to the baseline's p95 (module docstring)."""
    value = sum((scores[k].p50 + scores[k].p95) / (2.0 * baseline[k].p95) for k in baseline) / len(baseline)
    return float(value) if math.isfinite(value) else 1e3


def stage_of(params: dict, base: dict) -> dict:
    """The ``brush_schedule`` entry of a point of the search: the cut-off, and the layer of the
    base's switching gain at the searched slope."""
    layer = base["smc"]["switching_gain"] * base["smc"].get("c", 1.0) / params["layer_slope"]
    return {"above_rpm": float(params["above_rpm"]), "dob": {"cutoff_hz": float(params["cutoff_hz"])},
            "smc": {"boundary_layer": float(layer)}}


def staged(base: dict, stage) -> dict:
    """``base`` with the one stage ``stage`` (None: without a stage)."""
    design = {k: v for k, v in base.items() if k != "brush_schedule"}
    return design if stage is None else {**design, "brush_schedule": [stage]}


def stage_certificates(base: dict, stage: dict, requirements=None) -> dict:
    """The certificates over the band of the design in force above the stage's speed (the design
    built for a brush 1 rpm faster, ``ControllerConfig.scheduled``)."""
    config = load_dataclass(ControllerConfig, {**staged(base, stage), "allow_unstable_gains": True,
                                               "brush_rpm": stage["above_rpm"] + 1.0}, "design").scheduled()
    return config_certificates(config, requirements)


def _staged_scores(client, base: dict, stages, base_rows, sample, plant, engine: str = "batched") -> list:
    """The ``case_scores`` of ``base`` with each of ``stages`` (None: without one) on ``plant``: only
    the draws above a stage's speed are run, the others are ``base_rows`` (the base's own, on
    ``plant``), reused."""
    full = {s: draws for s, (draws, _) in sample.items()}
    calls, spans = [], []
    for stage in stages:
        keep = [] if stage is None else [k for k, r in enumerate(base_rows) if r["brush_rpm"] > stage["above_rpm"]]
        mine = supervised_calls(staged(base, stage), full, plant, list(sample)) if keep else []
        spans.append((slice(len(calls), len(calls) + len(keep)), keep))
        calls += [mine[k] for k in keep]
    rows = gather_draws(client, calls, engine) if calls else []
    out = []
    for span, keep in spans:
        merged = list(base_rows)
        for k, row in zip(keep, rows[span]):
            merged[k] = row
        out.append(case_scores(merged, sample))
    return out


def _first_candidate(base: dict, low_rpm: float):
    """Optuna's point of the base design's own stage, if it has exactly one, of only the searched
    settings, inside the searched ranges; else None."""
    schedule = base.get("brush_schedule") or []
    if len(schedule) != 1:
        return None
    stage = schedule[0]
    if not (set(stage) <= {"above_rpm", "dob", "smc"} and set(stage.get("dob", {})) <= {"cutoff_hz"}
            and set(stage.get("smc", {})) <= {"boundary_layer"}):
        return None
    point = {"above_rpm": float(stage.get("above_rpm", math.nan)),
             "cutoff_hz": float(stage.get("dob", {}).get("cutoff_hz", base["dob"]["cutoff_hz"])),
             "layer_slope": base["smc"]["switching_gain"] * base["smc"].get("c", 1.0)
             / float(stage.get("smc", {}).get("boundary_layer", base["smc"]["boundary_layer"]))}
    ranges = {"above_rpm": (low_rpm, TOP_RPM), "cutoff_hz": SPACE["cutoff_hz"], "layer_slope": SPACE["layer_slope"]}
    return point if all(ranges[k][0] <= v <= ranges[k][1] for k, v in point.items()) else None


def search_stage(client, base: dict, seed: int = 0, trials: int = STAGE_TRIALS, draws: int = STAGE_DRAWS,
                 stress: int = STRESS, pool: int = SCREEN_DRAWS, plant: str = "linear", scenarios=TUNE_SCENARIOS,
                 batch: int = 4, progress: bool = True, requirements=None, verify_plant: str | None = None,
                 verify_top: int = 3, engine: str = "batched") -> dict:
    """Search ``trials`` stages of ``base`` (module docstring). Returns {stage (None: none beat the
    design without one), design (base with it), objective, scores {case: CaseScore}, baseline (the
    thesis-tuned gains' scores), unstaged (base's scores and objective), rpm_range, trials: one
    record per candidate (number, stage, feasible, objective, scores), verified: one record per
    candidate scored again on ``verify_plant`` (stage, objective, scores, verified_objective,
    verified_scores), empty when ``verify_plant`` is None; the chosen one has the lowest of the
    larger of its two objectives}. ``objective`` and ``scores`` are those
    on ``plant``. ``engine``: the draws' (``tasks.gather_draws``: the same rows on either)."""
    import optuna


    for name, value, low in (("trials", trials, 1), ("draws", draws, 1), ("stress", stress, 0), ("pool", pool, 1),
                             ("verify_top", verify_top, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"stage search: {name} must be a whole number >= {low}, got {value!r}")
    if stress >= pool:
        raise ConfigError(f"stage search: the stress draws ({stress}) must be fewer than the pool ({pool})")
    scenarios = [s for s in scenarios if load_scenario(s).brush != "none"]
    if not scenarios:
        raise ConfigError("stage search: a brush stage needs a tuning scenario with a brush")
    low_rpm = max((load_scenario(s).brush_rpm for s in thesis_scenarios() if load_scenario(s).brush != "none"),
                  default=0.0)
    first = _first_candidate(base, low_rpm)
    base = staged(base, None)
    dist = load_distributions("default")
    req = requirements or Requirements.covering(dist)
    sample = stratified_sample(dist, seed, draws, stress, pool, scenarios)
    full = {s: d for s, (d, _) in sample.items()}
    runs = gather_draws(client, supervised_calls(controller_overrides(BASELINE), full, plant, scenarios)
                        + supervised_calls(base, full, plant, scenarios), engine, progress=progress,
                        desc="stage: baselines")
    baseline_rows, base_rows = runs[:len(runs) // 2], runs[len(runs) // 2:]
    baseline, unstaged = case_scores(baseline_rows, sample), case_scores(base_rows, sample)
    if not all(math.isfinite(v.p95) and v.p95 > 0 for v in baseline.values()):
        raise RuntimeError(f"stage search: the {BASELINE} gains did not run on every case: {baseline}")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=min(8, trials), multivariate=True))
    if first is not None:
        study.enqueue_trial(first)
    records = []
    bar = tqdm(total=trials, desc="stage", file=sys.stderr, disable=not progress)
    while len(records) < trials:
        asked = [study.ask() for _ in range(min(batch, trials - len(records)))]
        points = [{"above_rpm": t.suggest_float("above_rpm", low_rpm, TOP_RPM),
                   "cutoff_hz": t.suggest_float("cutoff_hz", *SPACE["cutoff_hz"], log=True),
                   "layer_slope": t.suggest_float("layer_slope", *SPACE["layer_slope"], log=True)} for t in asked]
        stages = [stage_of(p, base) for p in points]
        certs = [stage_certificates(base, s, req) for s in stages]
        simulated = iter(_staged_scores(client, base, [s for s, c in zip(stages, certs) if c["ok"]], base_rows,
                                        sample, plant, engine))
        for trial, stage, cert in zip(asked, stages, certs):
            for key, value in cert["violations"].items():   # > 0: violated
                trial.set_constraint(key, float(value))
            scores, value = None, 1e3 + sum(max(v, 0.0) for v in cert["violations"].values())
            if cert["ok"]:
                scores = next(simulated)
                value = objective(scores, baseline)
            study.tell(trial, value)
            records.append({"number": trial.number, "stage": stage, "feasible": cert["ok"], "objective": value,
                            "scores": scores, "certificates": cert})
            bar.update(1)
    bar.close()
    ranked = sorted([{"stage": None, "objective": objective(unstaged, baseline), "scores": unstaged,
                      "certificates": None}]
                    + [{k: t[k] for k in ("stage", "objective", "scores", "certificates")}
                       for t in records if t["feasible"]], key=lambda c: c["objective"])
    best, verified = ranked[0], []
    if verify_plant:
        top = ranked[:verify_top]
        verify_base = gather_draws(client, supervised_calls(base, full, verify_plant, scenarios), engine,
                                   progress=progress, desc=f"stage: {verify_plant}")
        for c, scores in zip(top, _staged_scores(client, base, [c["stage"] for c in top], verify_base, sample,
                                                 verify_plant, engine)):
            verified.append(dict(c, verified_scores=scores, verified_objective=objective(scores, baseline)))
        best = min(verified, key=lambda c: max(c["objective"], c["verified_objective"]))
    return dict(best, design=staged(base, best["stage"]), baseline=baseline,
                unstaged={"objective": objective(unstaged, baseline), "scores": unstaged},
                rpm_range=(low_rpm, TOP_RPM), trials=records, sample_sizes={s: len(d) for s, (d, _) in sample.items()},
                seed=seed, draws=draws, stress=stress, pool=pool, plant=plant, verified=verified,
                verify_plant=verify_plant, first_candidate=first)


def _stage_text(stage) -> str:
    if stage is None:
        return "no stage"
    return (f"above {stage['above_rpm']:.1f} rpm, Q {stage['dob']['cutoff_hz']:.2f} Hz, layer "
            f"{stage['smc']['boundary_layer']:.1f} N")


def stage_lines(found: dict) -> list:
    """The controller YAML's comment lines on the stage search ``found`` (``search_stage``)."""
    feasible = sum(t["feasible"] for t in found["trials"])
    sizes = ", ".join(f"{s} {n}" for s, n in found["sample_sizes"].items())
    lines = [f"# brush stage: ropeclean tune's stage search (montecarlo/stage_search.py), {len(found['trials'])} "
             f"candidates ({feasible} certified and simulated), above {found['rpm_range'][0]:g}-"
             f"{found['rpm_range'][1]:g} rpm; draws stratified by brush severity ({found['stress']} harshest of "
             f"{found['pool']}, {found['draws']} random; {sizes} simulated per mode), seed {found['seed']}, "
             f"{found['plant']} station, under the supervisor"]
    if found.get("first_candidate"):
        lines.append("# the first candidate was the base design's own stage")
    lines.append(f"# objective {found['objective']:.3f} (without a stage {found['unstaged']['objective']:.3f}): the "
                 f"mean over the DOB modes of (weighted p50 + p95) / 2 over {BASELINE}'s p95")
    for case, score in sorted(found["scores"].items()):
        base, un = found["baseline"][case], found["unstaged"]["scores"][case]
        lines.append(f"#   {case[0]} {case[1]}: weighted p95 {score.p95:.3f} N, p50 {score.p50:.3f} N, "
                     f"{score.took_over} taken over (without a stage {un.p95:.3f} / {un.p50:.3f} N, {un.took_over}; "
                     f"{BASELINE} {base.p95:.3f} / {base.p50:.3f} N, {base.took_over})")
    if found.get("verified"):
        lines.append(f"# the best {len(found['verified'])} scored again on the {found['verify_plant']} station, same "
                     "draws (objective there, on the search's station; chosen: the lowest of the larger):")
        for c in found["verified"]:
            mark = "  <- chosen" if c["stage"] == found["stage"] else ""
            lines.append(f"#   {_stage_text(c['stage'])}: {c['verified_objective']:.3f} ({c['objective']:.3f}){mark}")
    if found["stage"] is None:
        lines.append("# no stage beat the design without one: none written")
    else:
        c = found["certificates"]
        lines.append(f"# the stage's certificates: {c['band_plants']} band plants all stable, min gain margin "
                     f"{c['min_gain_margin_db']:.1f} dB, min phase margin {c['min_phase_margin_deg']:.1f} deg, "
                     f"||W2 T'|| {c['wt_inf']:.3f}, nut speed {c['nut_speed']:.3f} m/s; no thesis scenario runs its "
                     f"brush above {found['rpm_range'][0]:g} rpm, so none sees it")
    return lines


def stage_trial_rows(found: dict) -> list:
    """One row per searched stage (``search_stage``'s trials): its numbers, whether it was
    certified, its objective (and on the verify plant, where scored again) and, per case, its
    weighted p95, p50 and takeovers."""
    rows = []
    again = [c for c in found.get("verified", []) if c["stage"] is not None]
    for t in found["trials"]:
        row = {"number": t["number"], "above_rpm": t["stage"]["above_rpm"], "cutoff_hz": t["stage"]["dob"]["cutoff_hz"],
               "boundary_layer": t["stage"]["smc"]["boundary_layer"], "feasible": t["feasible"],
               "objective": t["objective"],
               "verified_objective": next((c["verified_objective"] for c in again if c["stage"] == t["stage"]),
                                          math.nan)}
        for case in found["baseline"]:   # every row has every column; nan where not simulated
            score = (t["scores"] or {}).get(case, CaseScore(math.nan, math.nan, math.nan))
            for key, value in score._asdict().items():
                row[f"{case[0]}_{case[1]}_{key}"] = value
        rows.append(row)
    return rows
