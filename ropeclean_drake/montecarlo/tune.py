"""Robust tuning: the controller design that minimises the 95th-percentile force STD
over the thesis's sinusoidal scenarios and a Monte-Carlo draw, among the designs that pass every
certificate of ``analysis.robust_design`` (checked before any simulation).

Two phases, and a third when asked. **Screen** (``montecarlo.screen``): Optuna's TPE sampler (seeded), the certificates'
violations as its constraints, searches ``--screen`` candidates scored by the linear loop's
prediction of a Monte-Carlo draw (cheap: no simulation), in which a predicted overload or a nut
speed beyond the supervisor's limit weighs as what it does in a run. **Simulate**: the best
``--budget`` certified candidates run the Monte-Carlo draws under the safety supervisor and the
simulated thesis scenarios nominally, one Dask task per (scenario, mode, draw), in parallel. The
objective of a candidate is the worst, over the scenarios and the two DOB modes, of its p95 STD
over the draws divided by the thesis-tuned gains' p95 on the same draws: < 0.7 means at least
30 % lower in every case.

The simulated draws are ``draws`` random ones and ``stress`` from the tail: the screen's draws
with the harshest brush (``brush_severity``). What fails in a run is a takeover (the supervisor's
overload: the DOB resonating with the brush on a stiff, lightly damped contact, or the SMC's
switching cycle; not the drives' speed, docs/montecarlo.md), and takeovers come in a few per cent of the
draws: a handful of random draws misses them about half the time, and the screen's steady, linear
prediction does not see the SMC's cycle (measured, docs/montecarlo.md). The stress draws over-weight the tail on
purpose, so a candidate scores well only when it takes over on few of them.

**Brush stage** (``--stage-trials``, ``montecarlo.stage_search``): the chosen design's stage
above a commanded brush speed, simulated on a sample stratified by brush severity.

Searched (SI; log-uniform): M, B, k0, kp, kd, ki, eta of (4.4)-(4.5), the Q filter's kind and
cut-off, and the SMC's lambda, switching gain Ks and boundary layer phi (c = 1: only Ks c / phi and
Ks matter, ``SmcConfig``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from ..analysis.robust_design import Requirements
from ..config import ConfigError
from ..control.designs import controller_overrides
from ..scenarios import load_scenario, run_config, run_scenario
from .batched_loop import run_grouped
from .distributions import load_distributions
from .sample import (
    BASELINE,
    STRESS,
    TUNE_MODES,
    TUNE_SCENARIOS,
    scenario_draws,
    stress_draws,
    supervised_calls,
    thesis_scenarios,
)
from .screen import SCREEN_DRAWS
from .screen import screen as screen_candidates
from .space import NOMINAL_TOLERANCE
from .stage_search import STAGE_DRAWS, search_stage, stage_lines
from .tasks import ENGINES, dask_client, gather, gather_draws


def nominal_std(scenario, mode: str, plant: str, design=None) -> float:
    """STD of one nominal run (no draw, no supervisor: the comparison table's run) with ``design``,
    or with the scenario's own gains when None; inf when the run raises (for a candidate, that
    is a violation)."""
    overrides = None if design is None else {**design, "allow_unstable_gains": True}
    try:
        return float(run_scenario(scenario, mode, plant, controller_overrides=overrides).metrics["std"])
    except Exception:   # noqa: BLE001 - an unstable candidate may blow a run up; it scores inf
        return math.inf


def nominal_stds(calls) -> list:
    """``nominal_std`` of each of ``calls`` [(scenario, mode, plant, design)] on the batched engine
    (``batched_loop.run_grouped``, the same numbers); a run it does not take, or whose batch raised,
    on Drake."""
    runs = []
    for scenario, mode, plant, design in calls:
        overrides = None if design is None else {**design, "allow_unstable_gains": True}
        try:
            runs.append(run_config(scenario, mode, plant, overrides))
        except Exception:   # noqa: BLE001 - nominal_std says inf for it
            runs.append(None)
    return [float(done[0].metrics_of(done[1], spread=True)["std"]) if done is not None else nominal_std(*call)
            for call, done in zip(calls, run_grouped(runs, metrics=False))]


nominal_std.batched = nominal_stds   # ``tasks.gather_draws`` runs nominal_std's calls many at once


def _nominal_calls(design, plant, scenarios) -> list:
    return [(nominal_std, scenario, mode, plant, design) for scenario in scenarios for mode in TUNE_MODES]


def _nominal_excess(stds, baseline) -> float:
    """max over the cases of std / baseline - 1 - NOMINAL_TOLERANCE (> 0: worse somewhere)."""
    excess = max((s / b - 1.0 for s, b in zip(stds, baseline)), default=0.0) - NOMINAL_TOLERANCE
    return float(excess) if math.isfinite(excess) else 1e3


def _p95_per_case(rows) -> dict:
    """{(scenario, mode): p95 of std} over the draws; inf when any run failed or gave no number."""
    cases = {}
    for r in rows:
        cases.setdefault((r["scenario"], r["mode"]), []).append(r["std"] if not r["error"] else math.nan)
    return {k: (float(np.percentile(v, 95)) if np.all(np.isfinite(v)) else math.inf) for k, v in cases.items()}


def verify(client, candidates, plant: str, scenarios) -> tuple:
    """(chosen candidate, its cases {(scenario, mode): (ours, baseline)}, whether it is no worse on
    every case): ``candidates`` in order of preference, each run nominally on ``plant`` on every
    scenario against the scenario's own gains; the first no worse (within NOMINAL_TOLERANCE) is
    chosen, else the one with the least excess."""
    cases = [(s, m) for s in scenarios for m in TUNE_MODES]
    calls = _nominal_calls(None, plant, scenarios)
    for c in candidates:
        calls += _nominal_calls(c["design"], plant, scenarios)
    stds = gather(client, calls)
    baseline = stds[:len(cases)]
    if not all(math.isfinite(v) for v in baseline):
        raise RuntimeError(f"tune: the scenarios' own gains did not run on the {plant} station: {baseline}")
    best = None
    for k, c in enumerate(candidates):
        mine = stds[len(cases) * (k + 1):len(cases) * (k + 2)]
        excess = _nominal_excess(mine, baseline)
        table = {case: (ours, base) for case, ours, base in zip(cases, mine, baseline)}
        if excess <= 0:
            return c, table, True
        if best is None or excess < best[0]:
            best = (excess, c, table)
    return best[1], best[2], False


def tune(budget: int = 8, seed: int = 0, draws: int = 4, client=None, workers=None, scheduler=None,
         plant: str = "linear", batch: int = 8, progress: bool = True, scenarios=TUNE_SCENARIOS,
         nominal_scenarios=None, verify_plant: str | None = "multibody", verify_top: int = 3,
         verify_scenarios=None, screen: int = 300, screen_draws: int = SCREEN_DRAWS, stress: int = STRESS,
         stage_trials: int = 0, stage_draws: int = STAGE_DRAWS, engine: str = "batched") -> dict:
    """Run the search (module docstring): ``screen`` candidates scored analytically over
    ``screen_draws`` draws (``montecarlo.screen``), the best ``budget`` certified ones simulated on
    ``draws`` random and ``stress`` harshest draws and nominally; ``batch`` candidates are
    screened at a time. Returns {design, objective, screen, p95 (per case, ours and the
    baseline's), certificates, nominal and verified tables, trials (one per screened candidate:
    number, screen, feasible, simulated, objective, nominal_excess)}. ``nominal_scenarios``:
    default the simulated thesis scenarios; ``verify_scenarios``: default every thesis scenario;
    ``verify_plant`` None skips the verification. ``stage_trials`` > 0: then search the chosen
    design's brush stage (``montecarlo.stage_search``, ``stage_draws`` random draws; under the key
    ``stage_search``, and the design gets the stage found). ``engine``: the simulated phase's
    supervised draws, its nominal runs and the stage search's on the batched engine or on Drake
    (``tasks.gather_draws``: the same rows); the verification runs on Drake."""

    for name, value, low in (("the budget", budget, 1), ("draws", draws, 1), ("screen", screen, 1),
                             ("screen_draws", screen_draws, 1), ("stress", stress, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"tune: {name} must be a whole number of candidates or draws >= {low}, got {value!r}")
    if isinstance(stage_trials, bool) or not isinstance(stage_trials, int) or stage_trials < 0:
        raise ConfigError(f"tune: the stage trials must be a whole number >= 0, got {stage_trials!r}")
    if stage_trials:
        if all(load_scenario(s).brush == "none" for s in scenarios):
            raise ConfigError("tune: a brush stage needs a tuning scenario with a brush; use --stage-trials 0")
    if engine not in ENGINES:
        raise ConfigError(f"tune: engine must be one of {list(ENGINES)}, got {engine!r}")
    if budget > screen:
        raise ConfigError(f"tune: the budget ({budget} simulated) cannot exceed the screen ({screen} candidates)")
    if stress > screen_draws:
        raise ConfigError(f"tune: the stress draws ({stress}) are chosen from the screen's {screen_draws}; "
                          "raise --screen-draws or lower --stress")
    if client is None:
        with dask_client(workers, scheduler) as own:
            return tune(budget, seed, draws, own, plant=plant, batch=batch, progress=progress, scenarios=scenarios,
                        nominal_scenarios=nominal_scenarios, verify_plant=verify_plant, verify_top=verify_top,
                        verify_scenarios=verify_scenarios, screen=screen, screen_draws=screen_draws, stress=stress,
                        stage_trials=stage_trials, stage_draws=stage_draws, engine=engine)
    dist = load_distributions("default")
    req = Requirements.covering(dist)
    baseline_design = controller_overrides(BASELINE)
    nominal_scenarios = list(thesis_scenarios("sim") if nominal_scenarios is None else nominal_scenarios)
    pool = scenario_draws(dist, seed + 1, screen_draws, scenarios)
    screened = screen_candidates(client, screen, seed, req, pool, TUNE_MODES, baseline_design, batch=batch,
                                 progress=progress, nominal=nominal_scenarios)
    candidates = [r for r in screened if r["certificates"]["ok"]][:budget]
    if not candidates:
        raise RuntimeError(f"tune: none of the {screen} screened candidates passed the certificates; raise --screen")

    sample = scenario_draws(dist, seed, draws, scenarios)
    for scenario, tail in stress_draws(pool, stress).items():
        sample[scenario] = sample[scenario] + tail
    baseline = _p95_per_case(gather_draws(client, supervised_calls(baseline_design, sample, plant, scenarios), engine))
    nominal_baseline = gather_draws(client, _nominal_calls(None, plant, nominal_scenarios), engine)
    if not all(math.isfinite(v) and v > 0 for v in list(baseline.values()) + nominal_baseline):
        raise RuntimeError(f"tune: the baselines did not run on every case: {baseline}, {nominal_baseline}")
    calls, spans = [], []
    for c in candidates:
        mine = (supervised_calls(c["design"], sample, plant, scenarios)
                + _nominal_calls(c["design"], plant, nominal_scenarios))
        spans.append(slice(len(calls), len(calls) + len(mine)))
        calls += mine
    rows = gather_draws(client, calls, engine, progress=progress, desc="simulate")
    nominal_cases = [(sc, m) for sc in nominal_scenarios for m in TUNE_MODES]
    ranked, simulated = [], {}
    for c, span in zip(candidates, spans):
        mine = rows[span]
        split = len(mine) - len(nominal_baseline)
        p95 = _p95_per_case(mine[:split])
        objective = float(max(p95[k] / baseline[k] for k in baseline))
        objective = objective if math.isfinite(objective) else 1e3
        excess = _nominal_excess(mine[split:], nominal_baseline)
        simulated[c["number"]] = (objective, excess)
        ranked.append({"design": c["design"], "objective": objective, "screen": c["screen"], "p95": p95,
                       "certificates": c["certificates"], "nominal_excess": excess,
                       "nominal": {case: (ours, base) for case, ours, base in zip(nominal_cases, mine[split:],
                                                                                  nominal_baseline)}})
    trials = []
    for r in screened:
        objective, excess = simulated.get(r["number"], (math.nan, math.nan))
        trials.append({"number": r["number"], "screen": r["screen"], "feasible": r["certificates"]["ok"],
                       "simulated": r["number"] in simulated, "objective": objective, "nominal_excess": excess})
    ranked.sort(key=lambda c: (c["nominal_excess"] > 0, c["objective"]))   # no worse nominally first
    if verify_plant:
        best, table, ok = verify(client, ranked[:verify_top], verify_plant,
                                 thesis_scenarios() if verify_scenarios is None else list(verify_scenarios))
    else:
        best, table, ok = ranked[0], {}, None
    best = dict(best, verified=table, verified_ok=ok, verify_plant=verify_plant)
    best["baseline_p95"] = baseline
    best["trials"] = sorted(trials, key=lambda t: t["number"])
    best["draws"], best["seed"], best["plant"], best["scenarios"] = draws, seed, plant, list(scenarios)
    best["screened"], best["screen_draws"], best["stress"] = screen, screen_draws, stress
    if stage_trials:
        found = search_stage(client, best["design"], seed, stage_trials, stage_draws, stress, screen_draws, plant,
                             scenarios, progress=progress, requirements=req, verify_plant=verify_plant,
                             verify_top=verify_top, engine=engine)
        best["design"], best["stage_search"] = found["design"], found
    return best


def tune_warnings(result: dict) -> list[str]:
    """What a user must know before using ``tune``'s design: worse than the baseline in its worst
    case (objective > 1), worse nominally than the scenarios' own gains, or refused by the
    verification; and that it was not verified when ``verify_plant`` was None."""
    out = []
    if result["objective"] > 1:
        out.append(f"the design is worse than {BASELINE}: its worst case's p95 STD is {result['objective']:.2f}x "
                   f"{BASELINE}'s (more --budget or --draws, or keep {BASELINE})")
    if result["nominal_excess"] > 0:
        out.append(f"the design is worse nominally than the scenarios' own gains (by more than {NOMINAL_TOLERANCE:.0%} "
                   f"in some scenario on the {result['plant']} station)")
    if result.get("verify_plant") is None:
        out.append("not verified on another station (--verify-plant none)")
    elif result.get("verified_ok") is False:
        out.append(f"no candidate passed the verification on the {result['verify_plant']} station: the best "
                   "unverified one is written")
    return out


def write_design(result: dict, path) -> None:
    """The controller YAML (``ControllerConfig`` keys), its provenance and certificates as comments,
    the ``tune_warnings`` first."""
    cert = result["certificates"]
    how = ("the lowest objective that the verification passed" if result.get("verify_plant") else
           "the lowest objective (not verified on another station)")
    lines = [f"# WARNING: {w}" for w in tune_warnings(result)]
    lines += [f"# ropeclean tune: among the certified candidates, no worse nominally first, {how} "
             "(module docstring of montecarlo/tune.py)",
             f"# objective {result['objective']:.3f} (the worst over {result['scenarios']} x {list(TUNE_MODES)} of p95 STD "
             f"/ {BASELINE}'s, {result['draws']} random and {result['stress']} stress draws, seed {result['seed']}, {result['plant']} station; "
             f"{len(result['trials'])} candidates screened over {result['screen_draws']} predicted draws, "
             f"{sum(t['feasible'] for t in result['trials'])} certified, "
             f"{sum(t['simulated'] for t in result['trials'])} simulated; screen {result['screen']:.3f})"]
    for (scenario, mode), value in sorted(result["p95"].items()):
        lines.append(f"#   {scenario} {mode}: p95 STD {value:.3f} N ({BASELINE}: "
                     f"{result['baseline_p95'][(scenario, mode)]:.3f} N)")
    lines.append(f"# certificates: Lambda Hurwitz {cert['lambda_hurwitz']}, {cert['band_plants']} band plants all "
                 f"stable, min gain margin {cert['min_gain_margin_db']:.1f} dB, min phase margin "
                 f"{cert['min_phase_margin_deg']:.1f} deg, ||W2 T'|| {cert['wt_inf']:.3f}, nut speed "
                 f"{cert['nut_speed']:.3f} m/s")
    worst = max(result["nominal"].items(), key=lambda kv: kv[1][0] / kv[1][1], default=None)
    if worst:
        (scenario, mode), (ours, base) = worst
        lines.append(f"# nominal ({result['plant']}): no worse than the scenarios' own gains within "
                     f"{NOMINAL_TOLERANCE:.0%}: {result['nominal_excess'] <= 0}; worst {scenario} {mode} "
                     f"{ours:.3f} N against {base:.3f} N")
    if result.get("verified"):
        (scenario, mode), (ours, base) = max(result["verified"].items(), key=lambda kv: kv[1][0] / kv[1][1])
        lines.append(f"# verified on the {result['verify_plant']} station, every thesis scenario: no worse "
                     f"{result['verified_ok']}; worst {scenario} {mode} {ours:.3f} N against {base:.3f} N")
    if result.get("stage_search"):
        lines += stage_lines(result["stage_search"])
    Path(path).write_text("\n".join(lines) + "\n" + yaml.safe_dump(result["design"], sort_keys=False))
