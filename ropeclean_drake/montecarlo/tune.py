"""Robust tuning (issue 14): the controller design that minimises the 95th-percentile force STD
over the thesis's sinusoidal scenarios and a Monte-Carlo draw, among the designs that pass every
certificate of ``analysis.robust_design`` (checked before any simulation).

The search is Optuna's TPE sampler (seeded) with the certificates' violations as its constraints;
an uncertified candidate is not simulated. Candidates are asked in batches and their runs go to the
Dask client as one task per (scenario, mode, draw), in parallel. The objective of a candidate is
the worst, over the scenarios and the two DOB modes, of its p95 STD over the draws divided by the
thesis-tuned gains' p95 on the same draws: < 0.7 means at least 30 % lower in every case.

Searched (SI; log-uniform): M, B, k0, kp, kd, ki, eta of (4.4)-(4.5), the Q filter's kind and
cut-off, and the SMC's lambda, switching gain Ks and boundary layer phi (c = 1: only Ks c / phi and
Ks matter, ``SmcConfig``).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..config import ConfigError

TUNE_SCENARIOS = ("sim_sine_0.4hz_30mm_brush", "sim_sine_0.1hz_30mm")
TUNE_MODES = ("ftic+dob", "ftic+dob+smc")
BASELINE = "thesis-tuned"

SPACE = {   # name: (low, high), log-uniform; the thesis's values lie inside
    "M": (200.0, 5000.0), "B": (5e3, 3e5), "k0": (1e4, 1e6), "kp": (0.5, 50.0), "kd": (1e-3, 0.5),
    "ki": (0.5, 100.0), "eta": (0.5, 30.0), "cutoff_hz": (0.3, 3.0),
    "lam": (0.1, 10.0), "switching_gain": (1e-3, 40e-3), "boundary_layer": (1.0, 30.0),
}
Q_KINDS = ("butterworth", "binomial")


def design_from_params(p: dict) -> dict:
    """The controller YAML mapping (``ControllerConfig`` keys) of a point of ``SPACE``."""
    return {"gains": {k: float(p[k]) for k in ("M", "B", "k0", "kp", "kd", "ki", "eta")},
            "dob": {"cutoff_hz": float(p["cutoff_hz"]), "kind": p["kind"]},
            "smc": {"c": 1.0, "lam": float(p["lam"]), "switching_gain": float(p["switching_gain"]),
                    "boundary_layer": float(p["boundary_layer"])}}


def design_certificates(design: dict) -> dict:
    """``robust_design.certificates`` of a controller mapping (gains, dob)."""
    from ..analysis.robust_design import certificates
    from ..config import load_dataclass
    from ..control import ControllerConfig
    config = load_dataclass(ControllerConfig, {**design, "allow_unstable_gains": True}, "design")
    return certificates(config.impedance_gains(), config.dob.cutoff_hz, config.dob.kind)


def _suggest(trial) -> dict:
    p = {name: trial.suggest_float(name, lo, hi, log=True) for name, (lo, hi) in SPACE.items()}
    p["kind"] = trial.suggest_categorical("kind", Q_KINDS)
    return p


def _p95_per_case(rows) -> dict:
    """{(scenario, mode): p95 of std} over the draws; inf when any run failed or gave no number."""
    cases = {}
    for r in rows:
        cases.setdefault((r["scenario"], r["mode"]), []).append(r["std"] if not r["error"] else math.nan)
    return {k: (float(np.percentile(v, 95)) if np.all(np.isfinite(v)) else math.inf) for k, v in cases.items()}


def _calls(design, draws, plant, scenarios) -> list:
    from .run import run_draw
    return [(run_draw, scenario, mode, plant, params, design, False)
            for scenario in scenarios for mode in TUNE_MODES for params in draws]


def tune(budget: int = 60, seed: int = 0, draws: int = 4, client=None, workers=None, scheduler=None,
         plant: str = "linear", batch: int = 4, progress: bool = True, scenarios=TUNE_SCENARIOS) -> dict:
    """Run the search; returns {design, objective, p95 (per case, ours and the baseline's),
    certificates, trials (a list of {number, objective, feasible, simulated})}."""
    import optuna

    from ..control.presets import controller_overrides
    from .distributions import draw, load_distributions
    from .run import dask_client, gather

    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ConfigError(f"tune: the budget must be a whole number of candidates >= 1, got {budget!r}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ConfigError(f"tune: draws must be a whole number >= 1, got {draws!r}")
    if client is None:
        with dask_client(workers, scheduler) as own:
            return tune(budget, seed, draws, own, plant=plant, batch=batch, progress=progress, scenarios=scenarios)
    from tqdm import tqdm
    dist = load_distributions("default")
    sample = [draw(dist, seed, i) for i in range(draws)]
    baseline_rows = gather(client, _calls(controller_overrides(BASELINE), sample, plant, scenarios))
    baseline = _p95_per_case(baseline_rows)
    if not all(math.isfinite(v) and v > 0 for v in baseline.values()):
        raise RuntimeError(f"tune: the baseline {BASELINE} did not run on every case: {baseline}")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, budget), multivariate=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    trials, best = [], None
    bar = tqdm(total=budget, desc="tune", file=sys.stderr, disable=not progress)
    done = 0
    while done < budget:
        asked = [study.ask() for _ in range(min(batch, budget - done))]
        pending, calls = [], []
        for trial in asked:
            design = design_from_params(_suggest(trial))
            cert = design_certificates(design)
            for key, value in cert["violations"].items():   # > 0: violated (Optuna >= 5 constraints)
                trial.set_constraint(key, float(value))
            mine = _calls(design, sample, plant, scenarios) if cert["ok"] else []
            pending.append((trial, design, cert, slice(len(calls), len(calls) + len(mine))))
            calls += mine
        rows = gather(client, calls)   # the batch's runs, in parallel
        for trial, design, cert, runs in pending:
            simulated = runs.stop > runs.start
            if simulated:
                p95 = _p95_per_case(rows[runs])
                objective = float(max(p95[k] / baseline[k] for k in baseline))
            else:
                p95, objective = {}, 10.0 + sum(max(v, 0.0) for v in cert["violations"].values())
            objective = objective if math.isfinite(objective) else 1e3
            study.tell(trial, objective)
            trials.append({"number": trial.number, "objective": objective, "feasible": cert["ok"],
                           "simulated": simulated})
            if cert["ok"] and (best is None or objective < best["objective"]):
                best = {"design": design, "objective": objective, "p95": p95, "certificates": cert}
            done += 1
            bar.update(1)
    bar.close()
    if best is None:
        raise RuntimeError(f"tune: none of the {budget} candidates passed the certificates; raise the budget")
    best["baseline_p95"] = baseline
    best["trials"] = trials
    best["draws"], best["seed"], best["plant"], best["scenarios"] = draws, seed, plant, list(scenarios)
    return best


def write_design(result: dict, path) -> None:
    """The controller YAML (``ControllerConfig`` keys), its provenance and certificates as comments."""
    import yaml
    from pathlib import Path
    cert = result["certificates"]
    lines = ["# ropeclean tune: the candidate with the lowest objective among those certified",
             f"# objective {result['objective']:.3f} (the worst over {result['scenarios']} x {list(TUNE_MODES)} of p95 STD "
             f"/ {BASELINE}'s, {result['draws']} draws, seed {result['seed']}, {result['plant']} station, "
             f"{len(result['trials'])} candidates, {sum(t['feasible'] for t in result['trials'])} certified)"]
    for (scenario, mode), value in sorted(result["p95"].items()):
        lines.append(f"#   {scenario} {mode}: p95 STD {value:.3f} N ({BASELINE}: "
                     f"{result['baseline_p95'][(scenario, mode)]:.3f} N)")
    lines.append(f"# certificates: Lambda Hurwitz {cert['lambda_hurwitz']}, {cert['band_plants']} band plants all "
                 f"stable, min gain margin {cert['min_gain_margin_db']:.1f} dB, min phase margin "
                 f"{cert['min_phase_margin_deg']:.1f} deg, ||W2 T'|| {cert['wt_inf']:.3f}, nut speed "
                 f"{cert['nut_speed']:.3f} m/s")
    Path(path).write_text("\n".join(lines) + "\n" + yaml.safe_dump(result["design"], sort_keys=False))
