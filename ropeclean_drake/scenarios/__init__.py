"""The thesis's scenarios (Ch. 5) as packaged YAML, and ``run_scenario``.

``list_scenarios()`` names them, ``load_scenario(name_or_path)`` reads one, ``run_scenario``
closes the loop (station + controller + disturbance) and returns a ``Result`` with the time
series and the metrics of ``analysis.metrics`` over the window from the disturbance's start to
the end of the run.
"""

from .catalog import SCENARIO_DIR, Scenario, list_scenarios, load_scenario
from .runner import (
           Result,
           RunConfig,
           ScenarioLoop,
           run_config,
           run_scenario,
           run_scenarios,
           scenario_loop,
)

__all__ = ["Scenario", "Result", "RunConfig", "ScenarioLoop", "SCENARIO_DIR", "list_scenarios", "load_scenario",
           "run_config", "run_scenario", "run_scenarios", "scenario_loop"]
