"""The tuner's simulated sample, shared by its phases (``montecarlo.tune``,
``montecarlo.stage_search``): the tuning scenarios and modes, the draws of each scenario, the
harshest of them by brush severity, and the supervised runs of a design on them."""

from __future__ import annotations

from ..scenarios import list_scenarios, load_scenario
from .distributions import draw
from .tasks import run_draw

TUNE_SCENARIOS = ("sim_sine_0.4hz_30mm_brush", "sim_sine_0.1hz_30mm")
TUNE_MODES = ("ftic+dob", "ftic+dob+smc")
BASELINE = "thesis-tuned"
STRESS = 12   # the harshest draws of the pool that the simulated phases add (``stress_draws``)


def brush_severity(params: dict, brushed: bool) -> float:
    """How hard a draw presses the loop: the brush's passive ripple rate ke e omega (as the product
    of the drawn scales), or the contact stiffness alone without a brush. Over 200 draws (seed 21)
    of the ``robust`` preset, every takeover was a draw in the top 32 % by it, in both DOB modes,
    and 7 (+DOB) and 8 (+DOB+SMC) of the 12 harshest were takeovers (docs/montecarlo.md)."""
    scale = params["brush_amplitude_scale"] * params["brush_rpm"] if brushed else 1.0
    return params["ke_scale"] * scale


def stress_draws(pool: dict, count: int) -> dict:
    """The ``count`` draws of each scenario's ``pool`` with the largest ``brush_severity``."""
    out = {}
    for scenario, draws in pool.items():
        brushed = load_scenario(scenario).brush != "none"
        out[scenario] = sorted(draws, key=lambda d: -brush_severity(d, brushed))[:count]
    return out


def thesis_scenarios(kind: str | None = None) -> list[str]:
    """The scenarios with thesis values (the comparison table's), of ``kind`` (sim, exp) if given."""
    return [n for n in list_scenarios() if load_scenario(n).thesis and (kind is None or n.startswith(kind + "_"))]



def supervised_calls(design, draws, plant, scenarios) -> list:
    """Supervised runs of every (scenario, mode, draw); ``draws`` maps a scenario to its draws."""
    return [(run_draw, scenario, mode, plant, params, design, True)
            for scenario in scenarios for mode in TUNE_MODES for params in draws[scenario]]


def scenario_draws(dist, seed: int, count: int, scenarios) -> dict:
    """Each scenario's draws, with the scenario's brush (as ``run_montecarlo`` draws them)."""
    out = {}
    for scenario in scenarios:
        brush = load_scenario(scenario).brush
        out[scenario] = [draw(dist, seed, i, brush if brush != "none" else None) for i in range(count)]
    return out
