"""``ropeclean reproduce``: the thesis's model against an independent route, the readings, the bounds,
the verdicts of cells and claims, and the outputs."""

from __future__ import annotations

import csv
import math

import control
import numpy as np
import pytest

from ropeclean_drake.analysis.cell_bounds import cell_force, plant_input_loop
from ropeclean_drake.analysis.disturbance_response import LOOP_DELAY
from ropeclean_drake.analysis.metrics import force_metrics
from ropeclean_drake.config import ConfigError
from ropeclean_drake.control.smc import SmcConfig, sliding_mode_system
from ropeclean_drake.model import loops
from ropeclean_drake.model.dob import DobConfig
from ropeclean_drake.model.gains import ImpedanceGains
from ropeclean_drake.reproduction import cells, claims, document, readings

GAINS = ImpedanceGains.load("thesis-sim")


def independent_force(table: str, rise_time: float, dob=None, delay: float = LOOP_DELAY) -> tuple:
    """(t, F) of a cell of the thesis's model by python-control's interconnection (not the
    polynomials of ``plant_input_loop``): F/w = (1 - Q) P / (1 + P C' e^{-s delay}) at P = Pn (Q = 0
    without ``dob``), forced response."""
    scenario = cells.table_scenario(table, rise_time)
    P = loops.nominal_plant()
    lag = control.tf(*control.pade(delay, 5))
    loop = control.feedback(P, -loops.impedance_controller(GAINS) * lag)
    if dob is not None:
        loop = (1 - loops.dob_q_filter(dob)) * loop
    t = np.arange(0.0, scenario.duration + 5e-4, 1e-3)
    w = scenario.disturbance.evaluate(t)[:, 0]
    force = scenario.force_reference + control.forced_response(loop, t, w).outputs
    return scenario, t, np.c_[force, force]


@pytest.mark.parametrize("table, metric, rise", [("5.4", "max_min", None), ("5.4", "std", None),
                                                 ("5.3", "max_min", None)])
def test_station_cells_against_python_control(table, metric, rise):
    """Three cells of the thesis's model (the Drake linear station, plant-input) within 1 % of the
    closed loop's forced response."""
    key = ("ftic", None, None, rise, readings.PERIOD)
    _, metrics = cells.thesis_model_run((table, key))
    scenario, t, force = independent_force(table, rise)
    expected = force_metrics(t, force, scenario.force_reference, scenario.metrics_window)[metric]
    assert metrics[(metric, "disturbance")] == pytest.approx(expected, rel=0.01)


def test_station_dob_cell_against_python_control():
    """The 0.4 Hz FTIC+DOB STD of the thesis's model within 2 % of the continuous loop's (the
    station's estimate is two samples late, the continuous DOB's is not)."""
    _, metrics = cells.thesis_model_run(("5.4", ("ftic+dob", 1.3, None, None, readings.PERIOD)))
    scenario, t, force = independent_force("5.4", None, DobConfig(cutoff_hz=1.3))
    expected = force_metrics(t, force, scenario.force_reference, scenario.metrics_window)["std"]
    assert metrics[("std", "disturbance")] == pytest.approx(expected, rel=0.02)


def test_plant_input_loop_is_the_interconnection():
    """The polynomial F/w of ``plant_input_loop`` equals the interconnection of its parts at a plant
    off Pn, with the DOB: (1 - Q) P / (1 - Q + Q P/Pn + P C' D)."""
    dob, scales = DobConfig(cutoff_hz=1.5), (1.02, 0.5, 1.0)
    loop = plant_input_loop(GAINS, dob, scales, delay=LOOP_DELAY)
    s = 2j * math.pi * np.array([0.05, 0.4, 1.7, 6.0])
    P, Pn = loops.plant_in_band(*scales)(s), loops.nominal_plant()(s)
    Q = loops.dob_q_filter(dob)(s)
    D = control.tf(*control.pade(LOOP_DELAY, 3))(s)
    C = -loops.impedance_controller(GAINS)(s)
    expected = (1 - Q) * P / (1 - Q + Q * P / Pn + P * C * D)
    np.testing.assert_allclose(loop(s), expected, rtol=1e-9)


def test_plant_input_loop_settles_a_step_to_zero():
    """FTIC's integral action (Eq. 4.16): a step at the plant's input leaves no force error."""
    t = np.arange(0.0, 15.0, 2e-3)
    force = cell_force(plant_input_loop(GAINS, DobConfig(cutoff_hz=2.0)), t, np.where(t > 1.0, 0.03, 0.0))
    assert abs(force[-1]) < 1e-3 * np.abs(force).max()


def test_the_0_1hz_ftic_cell_is_unreachable_with_its_bound():
    """With the Sec. 5.2 gains no plant of the band reaches the printed 37.66 N: the bound is
    about 21.6 N (+- 2 N)."""
    lo, hi = cells.linear_loop_range("5.3", "ftic", GAINS)["max_min"]
    assert 19.6 <= hi <= 23.6 and lo < hi
    assert cells.verdict(20.2, 37.66, lo, hi) == "unreachable"


def test_cell_verdicts():
    assert cells.verdict(7.0, 6.8, 4.0, 40.0) == "reproduced"
    assert cells.verdict(13.0, 6.8, 4.0, 40.0) == "differs"
    assert cells.verdict(13.0, 2.3, 4.0, 40.0) == "unreachable"


def values_with(cuts: dict) -> dict:
    """(table, mode, metric) values whose STD falls by the given % per step (DOB, then SMC)."""
    out = {}
    for table, (dob_cut, smc_cut) in cuts.items():
        ftic = 10.0
        dob = ftic * (1 - dob_cut / 100)
        for metric in ("std", "max_min"):
            out[(table, "ftic", metric)], out[(table, "ftic+dob", metric)] = ftic, dob
            out[(table, "ftic+dob+smc", metric)] = dob * (1 - smc_cut / 100)
    return out


def test_claim_status():
    """'more than', 'about' and the pattern's 15 points against the printed cut (Table 5.4: the
    SMC's STD cut against the DOB is 64 %)."""
    smc = next(c for c in claims.CLAIMS if c.name == "smc_0.4hz")
    assert claims.status(smc, values_with({"5.4": (50, 62)})) == "reproduced"
    assert claims.status(smc, values_with({"5.4": (50, 52)})) == "pattern"     # 12 points short of 64 %
    assert claims.status(smc, values_with({"5.4": (50, 45)})) == "fails"
    assert claims.status(smc, values_with({"5.4": (50, -5)})) == "fails"
    dob = next(c for c in claims.CLAIMS if c.name == "dob_0.1hz_std")
    assert claims.status(dob, values_with({"5.3": (85, 0)})) == "reproduced"
    assert claims.status(dob, values_with({"5.3": (75, 0)})) == "pattern"


def test_readings_share_one_run_per_key():
    """The window does not change a run, a sine has no rise, FTIC does not depend on the cut-off."""
    step = readings.readings(True)
    keys = {readings.run_key("ftic", r, True) for r in step}
    assert keys == {("ftic", None, None, rise, period) for rise in (0.0, 0.02)
                    for period in (readings.PERIOD, readings.FINE_PERIOD)}
    sine = readings.readings(False)
    assert {r.window for r in sine} == {"disturbance", "steady"} and {r.rise_time for r in sine} == {0.0}


def test_thesis_smc_is_the_sign_law():
    """kind: thesis switches by +-Ks whatever |s| (no layer), K2 as given; K2 is refused for ours."""
    config = SmcConfig(kind="thesis", switching_gain=5e-3, k2=2e-3)
    assert config.layer == 0.0 and config.sliding_k2(1e-3) == 2e-3
    system = sliding_mode_system(config, GAINS, 1e-3)
    context = system.CreateDefaultContext()
    state = np.zeros(10)
    state[1], state[6] = 1e-3, -1e-3   # s of side 1 barely positive, of side 2 barely negative
    context.SetDiscreteState(state)
    system.get_input_port().FixValue(context, np.zeros(4))
    dh = system.get_output_port().Eval(context)[:2]
    np.testing.assert_allclose(dh, [5e-3, -5e-3], atol=1e-12)
    with pytest.raises(ConfigError, match="k2"):
        SmcConfig(k2=1e-3)
    with pytest.raises(ConfigError, match="kind"):
        SmcConfig(kind="sign")


def printed(table, mode, metric):
    return claims.printed_values()[(table, mode, metric)]


def fake_thesis_model_run(job):
    """The printed cells at a 1.5 Hz cut-off, worse elsewhere: the reading the tables pick."""
    table, (mode, cutoff, switching_gain, rise, period) = job
    off = 1.0 + (abs(cutoff - 1.5) if cutoff else 0.0)
    return job, {(m, w): printed(table, mode, m) * off for m in readings.METRICS for w in readings.WINDOWS}


def fake_ladder_run(job):
    """'our contact' keeps the printed cells; 'our controller' makes every mode FTIC's."""
    rung, table, mode, key = job
    source = mode if rung == "contact" else "ftic"
    return job, {(m, w): printed(table, source, m) for m in readings.METRICS for w in readings.WINDOWS}


def test_reproduce_tabulates_writes_and_names_the_first_choice_that_changes_a_claim(tmp_path, monkeypatch):
    """The whole pipeline on stand-in runs (no simulation): one best reading per table (the one that
    fits), every claim reproduced under the thesis's model and 'physics' at the first rung that
    breaks it, the three CSVs, the page and the README block."""
    monkeypatch.setattr(document, "thesis_model_run", fake_thesis_model_run)
    monkeypatch.setattr(document, "ladder_run", fake_ladder_run)
    monkeypatch.setattr(document, "loop_range_job", lambda job: (job, {m: (0.0, 1e9) for m in readings.METRICS}))
    result = document.reproduce(processes=0, quiet=True, multibody=False)
    assert {cells.best_reading(result["runs"], t).cutoff_hz for t in readings.TABLES} == {1.5}
    rows = result["cells"]
    assert len(rows) == 6 * 3 * 2 and all(r["verdict"] == "reproduced" and r["best"] == r["thesis"] for r in rows)
    verdicts = {c["claim"]: (c["verdict"], c["cause"]) for c in result["claims"]}
    assert len(verdicts) == len(claims.CLAIMS)
    for name, (verdict, cause) in verdicts.items():
        assert verdict == "physics" and cause == claims.LADDER["controller"], name
    document.write_outputs(result, tmp_path)
    for name in ("reproduction.csv", "cutoffs.csv", "claims.csv", "claims.png"):
        assert (tmp_path / name).stat().st_size > 0
    table = list(csv.DictReader(open(tmp_path / "reproduction.csv")))
    assert {"table", "mode", "metric", "scenario", "thesis", "thesis_model", "best", "reading", "thesis_model_steady",
            "best_steady", "physical", "bound_lo", "bound_hi", "verdict"} <= set(table[0])
    assert {r["admitted_by"] for r in csv.DictReader(open(tmp_path / "cutoffs.csv"))} >= {"both", "(4.35)"}
    document.write_page(result, tmp_path / "docs" / "reproduction.md")
    text = (tmp_path / "docs" / "reproduction.md").read_text()
    assert "| refuted |" not in text and (tmp_path / "docs" / document.PAGE_FIGURE).exists()
    assert cells.best_reading(result["runs"], "5.4").label(False) in text


def test_the_0_4hz_dob_cells_within_30_percent_at_an_admitted_cutoff():
    """Under the thesis's model the 0.4 Hz, 30 mm FTIC+DOB cells (Table 5.4: 6.80 N, 3.66 N) come
    within 30 % in the steady state at 1.55 Hz (+21 %, -21 %), a cut-off the thesis's test (4.35) admits."""
    assert loops.admitting_tests(GAINS, DobConfig(cutoff_hz=1.55)) in ("(4.35)", "both")
    _, metrics = cells.thesis_model_run(("5.4", ("ftic+dob", 1.55, None, None, readings.PERIOD)))
    assert metrics[("max_min", "steady")] == pytest.approx(6.80, rel=0.30)
    assert metrics[("std", "steady")] == pytest.approx(3.66, rel=0.30)


@pytest.mark.slow
def test_the_sign_law_cuts_the_step_as_the_thesis_does_at_a_fine_period():
    """Table 5.2's SMC cut of the STD against FTIC+DOB (62 %) within 15 points, with the thesis's
    sign law (Ks 30 mm, c 1, K2 = c T) sampled at 0.25 ms, a step rising over 20 ms and the 1.3 Hz
    Q; sampled at 1 ms the chatter of the same law leaves less than half of that cut."""
    def std(mode, period):
        key = (mode, 1.3, 30e-3 if "smc" in mode else None, 0.02, period)
        return cells.thesis_model_run(("5.2", key))[1][("std", "disturbance")]

    fine = 100 * (1 - std("ftic+dob+smc", 2.5e-4) / std("ftic+dob", 2.5e-4))
    coarse = 100 * (1 - std("ftic+dob+smc", 1e-3) / std("ftic+dob", 1e-3))
    assert abs(fine - 62.0) <= 15.0 and coarse < fine / 2


def _square(job):
    return job, job * job


def test_run_store_keeps_runs_and_reuses_them(tmp_path):
    """An interrupted reproduce loses nothing: the runs are kept, and with ``reuse`` only the missing
    ones run again."""
    store = document.RunStore(tmp_path / "runs.pickle")
    assert store.map(_square, [1, 2], processes=0, label="", quiet=True) == {1: 1, 2: 4}
    again = document.RunStore(tmp_path / "runs.pickle", reuse=True)
    assert set(again.done) == {("_square", 1), ("_square", 2)}
    calls = []
    def counted(job):
        calls.append(job)
        return _square(job)
    counted.__name__ = "_square"
    assert again.map(counted, [1, 2, 3], processes=0, label="", quiet=True) == {1: 1, 2: 4, 3: 9}
    assert calls == [3]
    assert document.RunStore(tmp_path / "runs.pickle").done == {}   # without reuse: every run again


def test_readme_block_is_replaced_and_a_missing_block_refused(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{document.README_BEGIN}\nold\n{document.README_END}\nrest\n")
    claims_rows = [{"text": "a claim", "verdict": "physics", "cause": "our contact: the wall pushes"},
                   {"text": "another", "verdict": "reproduced", "cause": ""}]
    document.update_readme(readme, claims_rows)
    text = readme.read_text()
    assert "old" not in text and "| a claim | physics (our contact) |" in text and "| another | reproduced |" in text
    assert text.startswith("intro\n") and text.endswith("rest\n")
    readme.write_text("no block")
    with pytest.raises(ValueError, match="no block"):
        document.update_readme(readme, claims_rows)
