"""The tuner's second phase (issue 14): the brush stage of a design (``control.brush_schedule``),
that is above which commanded brush speed, and with which Q cut-off and SMC boundary layer, the
design hands over.

Simulated, not screened. The screen's linear prediction stays inside the SMC's layer, so it does not
see the switching cycle that a faster brush drives on a stiff wall. It rates a wider layer worse
(draw 180 of seed 21: predicted peak 5.3 N -> 18.7 N), while the simulation takes over less (README).
A stage has three numbers, so each candidate is simulated directly, under the supervisor, on the
brushed tuning scenarios in both DOB modes.

The sample is stratified by ``sample.brush_severity``, so that it sees the tail where the takeovers
are without over-weighting it:
- the top stratum is the ``stress`` harshest draws of a pool of ``pool`` (their share of the
  population is stress / pool);
- the rest of the population is represented by ``draws`` random draws below that stratum's
  threshold.

A case's score is the weighted 95th percentile of the STD over the sample (``weighted_percentile``).
Over 1000 draws, the p95 is set by whether more than 5 % of the draws are taken over: 9 % for the
design without its stage, 2.5 % with the hand-chosen one (README). A plain percentile of a sample
built to over-weight the tail would measure only the stress draws. The objective is the mean over
the cases (the DOB modes) of the candidate's score divided by the thesis-tuned gains' score on the
same sample. Not phase 1's worst case: the speed and the cut-off act on both modes, the layer only
on the SMC's, so a worst-case objective leaves the layer free whenever the DOB's case is the worse.
The first search did just that: it chose a 50 N layer (the DOB's case set its objective), whose
SMC was worse than the hand-chosen 12 N's over 1000 linear draws and missed the 30 % line on the
multibody station (README).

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

import dataclasses
import math
import sys

import numpy as np

from ..config import ConfigError
from .screen import SCREEN_DRAWS
from .space import SPACE, design_certificates
from .sample import (BASELINE, STRESS, TUNE_MODES, TUNE_SCENARIOS, brush_severity, scenario_draws,
                     stress_draws, supervised_calls, thesis_scenarios)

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


def stratified_sample(dist, seed: int, draws: int, stress: int, pool: int, scenarios) -> dict:
    """{scenario: (draws, weights)}: the ``stress`` harshest of a pool of ``pool`` draws (seed + 1,
    the screen's pool), weight 1 / pool each, and ``draws`` random draws (seed + 2) below their
    threshold, sharing 1 - stress / pool (module docstring). A random draw at or above the threshold
    belongs to the top stratum and is dropped."""
    from ..scenarios import load_scenario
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
        weights = [1.0 / pool] * len(top) + [(1.0 - len(top) / pool) / len(rest)] * len(rest)
        out[scenario] = (top + rest, weights)
    return out


def case_scores(rows, sample: dict) -> dict:
    """{(scenario, mode): (weighted p95 of the STD, takeovers)} of ``rows`` (in ``supervised_calls``' order
    over ``sample``); a failed run counts as inf."""
    out, k = {}, 0
    for scenario, (draws, weights) in sample.items():
        for mode in TUNE_MODES:
            mine = rows[k:k + len(draws)]
            k += len(draws)
            stds = [r["std"] if not r["error"] else math.inf for r in mine]
            out[(scenario, mode)] = (weighted_percentile(stds, weights, 95), sum(r["took_over"] is True for r in mine))
    return out


def objective(scores: dict, baseline: dict) -> float:
    """The mean over the cases of the weighted p95 relative to the baseline's (module docstring)."""
    value = sum(scores[k][0] / baseline[k][0] for k in baseline) / len(baseline)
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
    from ..config import load_dataclass
    from ..control import ControllerConfig
    config = load_dataclass(ControllerConfig, {**staged(base, stage), "allow_unstable_gains": True,
                                               "brush_rpm": stage["above_rpm"] + 1.0}, "design").scheduled()
    return design_certificates({**staged(base, None), "dob": dataclasses.asdict(config.dob)}, requirements)


def _merged_calls(design, base_rows, sample, plant, above_rpm):
    """(calls for the rows above ``above_rpm``, their positions in ``base_rows``)."""
    full = {s: draws for s, (draws, _) in sample.items()}
    calls = supervised_calls(design, full, plant, list(sample))
    keep = [k for k, r in enumerate(base_rows) if r["brush_rpm"] > above_rpm]
    return [calls[k] for k in keep], keep


def search_stage(client, base: dict, seed: int = 0, trials: int = STAGE_TRIALS, draws: int = STAGE_DRAWS,
                 stress: int = STRESS, pool: int = SCREEN_DRAWS, plant: str = "linear", scenarios=TUNE_SCENARIOS,
                 batch: int = 4, progress: bool = True, requirements=None) -> dict:
    """Search ``trials`` stages of ``base`` (module docstring). Returns {stage (None: none beat the
    design without one), design (base with it), objective, scores {case: (weighted p95, takeovers)},
    baseline (the thesis-tuned gains' scores), unstaged (base's scores and objective), rpm_range,
    trials: one record per candidate (number, stage, feasible, objective, scores)}."""
    import optuna
    from tqdm import tqdm

    from ..analysis.robust_design import Requirements
    from ..control.presets import controller_overrides
    from ..scenarios import load_scenario
    from .distributions import load_distributions
    from .run import gather

    for name, value, low in (("trials", trials, 1), ("draws", draws, 1), ("stress", stress, 0), ("pool", pool, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"stage search: {name} must be a whole number >= {low}, got {value!r}")
    if stress >= pool:
        raise ConfigError(f"stage search: the stress draws ({stress}) must be fewer than the pool ({pool})")
    scenarios = [s for s in scenarios if load_scenario(s).brush != "none"]
    if not scenarios:
        raise ConfigError("stage search: a brush stage needs a tuning scenario with a brush")
    base = staged(base, None)
    low_rpm = max((load_scenario(s).brush_rpm for s in thesis_scenarios() if load_scenario(s).brush != "none"),
                  default=0.0)
    dist = load_distributions("default")
    req = requirements or Requirements.covering(dist)
    sample = stratified_sample(dist, seed, draws, stress, pool, scenarios)
    full = {s: d for s, (d, _) in sample.items()}
    runs = gather(client, supervised_calls(controller_overrides(BASELINE), full, plant, scenarios)
                  + supervised_calls(base, full, plant, scenarios), progress=progress, desc="stage: baselines")
    baseline_rows, base_rows = runs[:len(runs) // 2], runs[len(runs) // 2:]
    baseline, unstaged = case_scores(baseline_rows, sample), case_scores(base_rows, sample)
    if not all(math.isfinite(v[0]) and v[0] > 0 for v in baseline.values()):
        raise RuntimeError(f"stage search: the {BASELINE} gains did not run on every case: {baseline}")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=min(8, trials), multivariate=True))
    best = {"stage": None, "objective": objective(unstaged, baseline), "scores": unstaged}
    records = []
    bar = tqdm(total=trials, desc="stage", file=sys.stderr, disable=not progress)
    while len(records) < trials:
        asked = [study.ask() for _ in range(min(batch, trials - len(records)))]
        points = [{"above_rpm": t.suggest_float("above_rpm", low_rpm, TOP_RPM),
                   "cutoff_hz": t.suggest_float("cutoff_hz", *SPACE["cutoff_hz"], log=True),
                   "layer_slope": t.suggest_float("layer_slope", *SPACE["layer_slope"], log=True)} for t in asked]
        stages = [stage_of(p, base) for p in points]
        certs = [stage_certificates(base, s, req) for s in stages]
        calls, spans = [], []
        for stage, cert in zip(stages, certs):
            mine, keep = _merged_calls(staged(base, stage), base_rows, sample, plant, stage["above_rpm"]) \
                if cert["ok"] else ([], [])
            spans.append((slice(len(calls), len(calls) + len(mine)), keep))
            calls += mine
        rows = gather(client, calls)
        for trial, stage, cert, (span, keep) in zip(asked, stages, certs, spans):
            for key, value in cert["violations"].items():   # > 0: violated
                trial.set_constraint(key, float(value))
            scores, value = None, 1e3 + sum(max(v, 0.0) for v in cert["violations"].values())
            if cert["ok"]:
                merged = list(base_rows)
                for k, row in zip(keep, rows[span]):
                    merged[k] = row
                scores = case_scores(merged, sample)
                value = objective(scores, baseline)
                if value < best["objective"]:
                    best = {"stage": stage, "objective": value, "scores": scores}
            study.tell(trial, value)
            records.append({"number": trial.number, "stage": stage, "feasible": cert["ok"], "objective": value,
                            "scores": scores, "certificates": cert})
            bar.update(1)
    bar.close()
    return dict(best, design=staged(base, best["stage"]), baseline=baseline,
                unstaged={"objective": objective(unstaged, baseline), "scores": unstaged},
                rpm_range=(low_rpm, TOP_RPM), trials=records, sample_sizes={s: len(d) for s, (d, _) in sample.items()},
                certificates=None if best["stage"] is None else stage_certificates(base, best["stage"], req),
                seed=seed, draws=draws, stress=stress, pool=pool, plant=plant)


def stage_lines(found: dict) -> list:
    """The controller YAML's comment lines on the stage search ``found`` (``search_stage``)."""
    feasible = sum(t["feasible"] for t in found["trials"])
    sizes = ", ".join(f"{s} {n}" for s, n in found["sample_sizes"].items())
    lines = [f"# brush stage: ropeclean tune's stage search (montecarlo/stage_search.py), {len(found['trials'])} "
             f"candidates ({feasible} certified and simulated), above {found['rpm_range'][0]:g}-"
             f"{found['rpm_range'][1]:g} rpm; draws stratified by brush severity ({found['stress']} harshest of "
             f"{found['pool']}, {found['draws']} random; {sizes} simulated per mode), seed {found['seed']}, "
             f"{found['plant']} station, under the supervisor",
             f"# objective {found['objective']:.3f} (without a stage {found['unstaged']['objective']:.3f}): the mean "
             f"over the DOB modes of the weighted p95 STD / {BASELINE}'s"]
    for case, (p95, took) in sorted(found["scores"].items()):
        base, base_took = found["baseline"][case]
        un, un_took = found["unstaged"]["scores"][case]
        lines.append(f"#   {case[0]} {case[1]}: weighted p95 {p95:.3f} N, {took} taken over (without a stage "
                     f"{un:.3f} N, {un_took}; {BASELINE} {base:.3f} N, {base_took})")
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
    certified, its objective and, per case, its weighted p95 and takeovers."""
    rows = []
    for t in found["trials"]:
        row = {"number": t["number"], "above_rpm": t["stage"]["above_rpm"], "cutoff_hz": t["stage"]["dob"]["cutoff_hz"],
               "boundary_layer": t["stage"]["smc"]["boundary_layer"], "feasible": t["feasible"],
               "objective": t["objective"]}
        for case in found["baseline"]:   # every row has every column; nan where not simulated
            p95, took = (t["scores"] or {}).get(case, (math.nan, math.nan))
            row[f"{case[0]}_{case[1]}_p95"], row[f"{case[0]}_{case[1]}_took_over"] = p95, took
        rows.append(row)
    return rows
