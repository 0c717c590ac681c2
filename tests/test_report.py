"""Figures a reader would rather look at than the table."""

from ropeclean_drake import report
from ropeclean_drake.scenarios import load_scenario, run_scenario


def test_scenario_figure_shows_the_wall_the_thesis_and_a_zoom_on_the_step(tmp_path):
    scenario = load_scenario("sim_step_30mm")
    results = {m: run_scenario(scenario, m, "linear") for m in ("ftic", "ftic+dob")}
    drawn = report.plot_scenario(results, scenario, tmp_path / "step.png")
    assert (tmp_path / "step.png").stat().st_size > 10_000
    assert drawn["titles"][0] == "wall disturbance" and drawn["titles"][-1].startswith("zoom")
    assert any("thesis 18.76 / 182.3 N" in text for text in drawn["legends"])     # Table 5.2 beside ours
    lo, hi = drawn["ylim"]
    assert hi - lo < 100      # the step's brief spike does not flatten the tracking


def test_comparison_legend_is_clear_of_the_bars(tmp_path):
    rows = [{"scenario": s, "mode": m, "std": 1.0, "thesis_std": 2.0} for s in ("sim_step_30mm", "exp_step_50mm")
            for m in report.MODES]
    drawn = report.plot_comparison(rows, tmp_path / "c.png")
    assert drawn["title"] and not drawn["legend_overlaps_axes"]
