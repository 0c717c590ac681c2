"""Calibration to the thesis's cells: the cells and claims, the fit recovering known
parameters from cells the model itself made, and the command's refusals."""

import math

import pytest

from conftest import example
from ropeclean_drake.calibration import CLAIMS, table_cells
from ropeclean_drake.calibration.cells import BENCH_SINES
from ropeclean_drake.calibration.fit import Unknown, brush_unknowns, fit_group, noise_bound, predict, run_parameters
from ropeclean_drake.cli import main
from ropeclean_drake.config import ConfigError


def test_the_cells_are_the_tables_and_the_claims_are_the_thesis_s_own_numbers():
    cells = table_cells()
    fit = [c for c in cells if c.role == "fit"]
    assert len(fit) == 16 and all(c.mode == "ftic" for c in fit)   # Table 5.10 (12) + 5.2 and 5.6 (4)
    assert len([c for c in cells if c.role == "predict"]) >= 12
    cell = {c.key: c.thesis for c in cells}
    assert cell[("exp_sine_0.4hz_general", "ftic", "std")] == 6.69
    assert cell[("exp_step_50mm", "ftic+dob", "max_min")] == 13.6            # Table 5.11, predicted
    thesis = {claim.percent: claim.cut(cell) for claim in CLAIMS}
    for percent, cut in thesis.items():    # 58 %, 66 %, 65 %, 71 % (Sec. 5.2) and 62 % (Table 5.2)
        assert cut == pytest.approx(percent, abs=0.5)


def test_the_parameters_go_to_the_runs_they_describe():
    theta = {"ke_spiral": 0.5, "amplitude_spiral": 2.0, "noise_spiral": 0.2, "ke_general": 0.7, "rise_time": 0.1,
             "be_step": 1.5, "window": 1.2, "wall_scale": 0.5}
    assert run_parameters("exp_sine_0.1hz_spiral", theta) == {"ke": 0.5, "amplitude": 2.0, "noise": 0.2,
                                                              "wall_scale": 0.5}
    # the wall scale is of the bench's sines only: a step's 50 mm and the angle's +-3.5 deg are unambiguous
    assert run_parameters("exp_step_50mm", theta) == {"ke": 0.7, "rise_time": 0.1, "window": 1.2}
    assert "wall_scale" not in run_parameters("exp_angle_3.5deg", theta)
    assert run_parameters("sim_step_30mm", theta) == {"be": 1.5, "rise_time": 0.1, "window": 1.2}
    assert run_parameters("sim_sine_0.1hz_30mm", theta) == {}
    # the noise may not exceed what the brush's quietest reading allows: Table 5.10's spiral DOB+SMC
    # row spans 2.7 N, which a white noise of sigma spans 7.8 sigma of over 2 x 10^4 samples
    assert noise_bound("spiral") == pytest.approx(2.7 / 7.8)
    assert {u.name: u.high for u in brush_unknowns("general")}["noise_general"] == pytest.approx(5.2 / 7.8)
    # each brush's contact within the Monte-Carlo's band on glass (the project's one statement of it)
    from ropeclean_drake.montecarlo.distributions import load_distributions
    for brush in BENCH_SINES:
        ke = {u.name: u for u in brush_unknowns(brush)}[f"ke_{brush}"]
        assert (ke.low, ke.high) == tuple(load_distributions().contact["glass"][brush].ke_scale)
        assert ke.low <= ke.start <= ke.high
    assert {u.name: (u.low, u.high) for u in brush_unknowns("v")}["ke_v"] == (0.7, 1.2)
    # the bench controller's scales go to the bench runs only
    gains = {"kp_scale": 0.5, "ki_scale": 0.4, "B_scale": 0.3}
    assert run_parameters("exp_sine_0.4hz_v", gains) == gains
    assert run_parameters("sim_sine_0.4hz_30mm", gains) == {}
    # the sensitivity's disturbance scale multiplies every component's amplitude, after the rise and wall scale
    from ropeclean_drake.calibration.fit import component_under
    from ropeclean_drake.scenarios import load_scenario
    angle, = load_scenario("exp_angle_3.5deg").wall
    assert component_under(angle, {"disturbance_scale": 0.3}).amplitude == pytest.approx(0.3 * angle.amplitude)
    step, = load_scenario("exp_step_50mm").wall
    scaled = component_under(step, {"disturbance_scale": 0.3, "rise_time": 2.0})
    assert (scaled.amplitude, scaled.rise_time) == (pytest.approx(0.015), 2.0)
    sine, = load_scenario("exp_sine_0.4hz_v").wall
    assert component_under(sine, {"wall_scale": 0.5, "disturbance_scale": 0.5}).amplitude == \
        pytest.approx(0.25 * sine.amplitude)


def test_a_bench_cell_is_of_the_load_cells_readings_and_a_step_s_window_is_the_fitted_one():
    """What ``run_cell`` returns is the metrics of the same run read as the thesis read it: a bench
    scenario's of the measured forces, with the noise and the sine's amplitude asked for; a step's
    over the window asked for."""
    import dataclasses

    from ropeclean_drake.analysis.metrics import force_metrics
    from ropeclean_drake.calibration.fit import run_cell
    from ropeclean_drake.scenarios import load_scenario, run_scenario

    sc = load_scenario("exp_sine_0.4hz_spiral")
    cell = run_cell(sc.name, "ftic", "linear", None, {"noise": 0.3, "wall_scale": 0.5})
    sc = dataclasses.replace(sc, wall=[dataclasses.replace(sc.wall[0], amplitude=0.015)])
    run = run_scenario(sc, "ftic", "linear", station_overrides={"load_cell": {"noise_std": 0.3}})
    read = force_metrics(run.t, run.force_measured, sc.force_reference, sc.metrics_window)
    assert cell == pytest.approx({m: read[m] for m in ("max_min", "std")}, rel=1e-9)
    # a 0.3 N noise widens the reading's max-min by more than 1 N (1.3 N measured) and moves its STD by less than 0.1 N
    assert cell["max_min"] - run.metrics["max_min"] > 1.0 and abs(cell["std"] - run.metrics["std"]) < 0.1

    step = load_scenario("sim_step_30mm")
    cell = run_cell(step.name, "ftic", "linear", None, {"window": 1.0})
    run = run_scenario(step, "ftic", "linear")
    start = step.metrics_window[0]
    over = force_metrics(run.t, run.force, step.force_reference, (start, start + 1.0))
    assert cell == pytest.approx({m: over[m] for m in ("max_min", "std")}, rel=1e-9)
    assert cell["std"] > 2.0 * run.metrics["std"]   # the step's 1 s after it against the whole 10 s

    # a scaled gain is the preset's with that gain scaled, the others as they were
    from ropeclean_drake.model.gains import PRESETS
    sc = load_scenario("exp_sine_0.4hz_v")
    cell = run_cell(sc.name, "ftic", "linear", "thesis-sim", {"B_scale": 0.5})
    gains = dataclasses.replace(PRESETS["thesis-sim"], B=0.5 * PRESETS["thesis-sim"].B)
    run = run_scenario(dataclasses.replace(sc, gains=gains), "ftic", "linear")
    read = force_metrics(run.t, run.force_measured, sc.force_reference, sc.metrics_window)
    assert cell == pytest.approx({m: read[m] for m in ("max_min", "std")}, rel=1e-9)
    assert cell != pytest.approx(run_cell(sc.name, "ftic", "linear", "thesis-sim", {}), rel=0.01)

    # the SMC's layer slope scaled is the SMC run with phi divided by the scale; other modes ignore it
    from ropeclean_drake.control.smc import SmcConfig
    cell = run_cell(sc.name, "ftic+dob+smc", "linear", None, {"smc_slope_scale": 0.25})
    run = run_scenario(sc, "ftic+dob+smc", "linear",
                       controller_overrides={"smc": {"boundary_layer": 4 * SmcConfig().boundary_layer}})
    read = force_metrics(run.t, run.force_measured, sc.force_reference, sc.metrics_window)
    assert cell == pytest.approx({m: read[m] for m in ("max_min", "std")}, rel=1e-9)
    assert cell["std"] > 1.1 * run_cell(sc.name, "ftic+dob+smc", "linear", None, {})["std"]   # a softer SMC does less
    assert run_cell(sc.name, "ftic+dob", "linear", None, {"smc_slope_scale": 0.25}) == \
        pytest.approx(run_cell(sc.name, "ftic+dob", "linear", None, {}), rel=1e-12)


def test_the_batched_engine_gives_every_cell_run_cell_gives_to_the_bit(dask_cluster):
    """A calibration's runs on the batched engine (``runs.gather_cells``: the fused loop, chunks of
    calls) against ``run_cell`` on Drake: every kind of parameter a cell takes, modes and walls of
    different lengths in one chunk, bench readings and true forces; the same numbers exactly."""
    from ropeclean_drake.calibration.runs import gather_cells, run_cell
    calls = [("exp_sine_0.4hz_general", "ftic", "linear", "thesis-tuned",
              {"ke": 0.8, "amplitude": 1.5, "noise": 0.2, "wall_scale": 0.5, "phase": 1.0}),
             ("exp_sine_0.4hz_v", "ftic", "linear", "thesis-sim", {"amplitude": 0.0, "kp_scale": 1.5, "B_scale": 0.7}),
             ("sim_step_30mm", "ftic", "linear", None, {"be": 1.5, "rise_time": 0.1, "window": 1.2}),
             ("exp_step_50mm", "ftic+dob", "linear", "thesis-tuned", {"ke": 0.7, "rise_time": 0.1}),
             ("exp_sine_0.4hz_spiral", "ftic+dob+smc", "linear", None, {"smc_slope_scale": 0.5, "disturbance_scale": 0.5})]
    batched = gather_cells(dask_cluster, [(run_cell, *c) for c in calls], "batched")
    assert batched == [run_cell(*c) for c in calls]
    assert len({r["std"] for r in batched}) == len(calls)   # five different runs
    with pytest.raises(ConfigError, match="engine must be one of"):
        gather_cells(dask_cluster, [], "fast")


@pytest.mark.slow
def test_the_fit_recovers_known_parameters_from_cells_the_model_made(dask_cluster, tmp_path):
    """The general brush's FTIC cells made by the linear station with ke x 0.5 and 1.6 x the brush's
    eccentricity; fitted from the nominal start, the two come back within 3 % and the cells within
    1 %."""
    client = dask_cluster
    from ropeclean_drake.calibration.cells import Cell

    import yaml
    from ropeclean_drake.scenarios import SCENARIO_DIR
    truth = {"ke_general": 0.5, "amplitude_general": 1.6, "be_general": 1.0, "phase_general": 0.0}
    unknowns = (Unknown("ke_general", 0.2, 2.0, 1.0, ""), Unknown("amplitude_general", 0.3, 3.0, 1.0, ""))
    scenarios = []
    for name in BENCH_SINES["general"]:   # one period of each sine after its start, not two
        data = yaml.safe_load((SCENARIO_DIR / f"{name}.yaml").read_text())
        frequency = min(c["frequency"] for c in data["wall"] if c["kind"] == "sine")
        data["duration"] = min(data["duration"], 1.0 + 1.0 / frequency)
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data))
        scenarios.append(str(path))
    made = predict(client, [Cell(s, "ftic", m, 1.0, "fit") for s in scenarios for m in ("max_min", "std")],
                   truth, "thesis-tuned")
    cells = [Cell(s, "ftic", m, made[(s, "ftic", m)], "fit") for s in scenarios for m in ("max_min", "std")]
    import io

    from tqdm import tqdm
    bar = tqdm(file=io.StringIO())  # the progress bar calibrate shows (no total): every run moves it
    fitted = fit_group(client, unknowns, cells, "linear", "thesis-tuned",
                       fixed={"be_general": 1.0, "phase_general": 0.0}, max_nfev=8, bar=bar)
    assert bar.n >= 2 * (1 + len(unknowns))        # each evaluation's runs, the Jacobian's included
    for name in ("ke_general", "amplitude_general"):
        assert fitted["theta"][name] == pytest.approx(truth[name], rel=0.03)
        assert math.isfinite(fitted["std"][name])
    # with a 10 % uncertainty per cell the stiffness is pinned (sigma 9 % measured), the
    # eccentricity, which moves the cells less, is not (sigma about 50 %)
    assert fitted["pinned"]["ke_general"] and fitted["std"]["ke_general"] < fitted["std"]["amplitude_general"]
    for c in cells:
        assert fitted["values"][c.key] == pytest.approx(c.thesis, rel=0.01)


def test_the_brush_s_share_of_a_reading_and_the_thesis_s_bound_on_it(dask_cluster):
    """The thesis's own simulations say its DOB amplifies its brush 1.82 x (Tables 5.3 / 5.7: the
    brush adds 1.70 N of STD under FTIC, 3.09 N under FTIC+DOB), so a bench DOB cell bounds the
    brush's share of the FTIC reading. Ours, measured by removing the brush, scales as a linear loop
    says: with the eccentricity doubled the brush's variance is about four times as large."""
    client = dask_cluster
    from ropeclean_drake.calibration.cells import thesis_brush_share_bounds, thesis_dob_brush_gain
    from ropeclean_drake.calibration.fit import brush_shares

    assert thesis_dob_brush_gain() == pytest.approx(((3.78 ** 2 - 2.18 ** 2) / (12.07 ** 2 - 11.95 ** 2)) ** 0.5)
    assert thesis_brush_share_bounds()["exp_sine_0.1hz_spiral"] == pytest.approx((0.65 / 1.8189) ** 2 / 4.13 ** 2,
                                                                                 rel=1e-3)   # 0.75 %
    theta = {"amplitude_spiral": 1.0, "phase_spiral": 0.0}
    one = brush_shares(client, theta, "thesis-sim", scenarios=["exp_sine_0.4hz_spiral"])["exp_sine_0.4hz_spiral"]
    two = brush_shares(client, {**theta, "amplitude_spiral": 2.0}, "thesis-sim",
                       scenarios=["exp_sine_0.4hz_spiral"])["exp_sine_0.4hz_spiral"]
    assert 0.0 < one < 1.0
    # measured 0.023 and 0.075 against 0.086 for exact scaling: over 10 s the brush's ripple and the
    # wall's error are not quite uncorrelated
    assert two == pytest.approx(4 * one / (4 * one + 1 - one), rel=0.15)


def test_calibrate_refuses_bad_arguments(capsys):
    assert main(["calibrate", "--max-evals", "0", "--out", "x"]) == 2
    assert "--max-evals" in capsys.readouterr().err
    from ropeclean_drake.calibration import calibrate
    from ropeclean_drake.config import ConfigError
    with pytest.raises(ConfigError, match="bench gains"):
        calibrate(None, table_cells(), gains_candidates=("made-up",))


def run_main(module, argv, capsys) -> tuple:
    """(exit code, stdout, stderr) of ``module.main(argv)``; argparse's exits included."""
    try:
        code = module.main(argv)
    except SystemExit as stop:
        code = stop.code
    out = capsys.readouterr()
    if isinstance(code, str):   # SystemExit("message"): Python prints it and exits 1
        return 1, out.out, out.err + code
    return code, out.out, out.err


def test_the_reach_example_explains_itself_and_refuses_a_bad_count(capsys):
    """``examples/calibration_reach.py`` imports what it fits with (its ``--help``) and refuses zero iterations,
    and the bench's gain scales on the simulated steps."""
    reach = example("calibration_reach")
    code, out, _ = run_main(reach, ["--help"], capsys)
    assert code == 0 and "every cell" in out and "--joint" in out
    code, _, err = run_main(reach, ["--max-evals", "0"], capsys)
    assert code == 2 and "--max-evals must be at least 1" in err
    assert "--steps" in out and "--fit-ftic" in out and "--plant" in out
    code, _, err = run_main(reach, ["--steps", "--joint"], capsys)
    assert code == 2 and "the simulated steps run the thesis's own" in err


def test_the_sensitivity_example_reads_a_calibration_and_refuses_what_it_cannot_use(tmp_path, capsys):
    """``examples/calibration_sensitivity.py`` explains itself, takes the fitted values of a calibration's
    parameters.csv (the bench's fixed ones added), and refuses a missing file or a non-positive scale."""
    module = example("calibration_sensitivity")
    code, out, _ = run_main(module, ["--help"], capsys)
    assert code == 0 and "--smc-slopes" in out and "--bench-rises" in out and "parameters.csv" in out
    code, _, err = run_main(module, ["--from", str(tmp_path)], capsys)
    assert code != 0 and "parameters.csv: not found" in err
    code, _, err = run_main(module, ["--from", str(tmp_path), "--smc-slopes", "0"], capsys)
    assert code == 2 and "must be positive" in err

    (tmp_path / "parameters.csv").write_text("name,value,unit\nwall_scale,0.3,x\nke_v,0.7,x\n")
    theta = module.read_theta(tmp_path)
    assert theta["wall_scale"] == 0.3 and theta["ke_v"] == 0.7 and theta["be_general"] == 1.0


def test_calibrate_writes_its_tables_into_the_page_between_its_markers(tmp_path, capsys):
    """The docs' results are the command's: every cell and unknown in the block, the prose around it
    untouched; a page without the block is refused before the fit starts."""
    from ropeclean_drake.calibration import outputs, table_cells
    from ropeclean_drake.calibration.fit import Unknown
    from ropeclean_drake.cli import main
    cells = table_cells()
    ours = {c.key: 1.5 * c.thesis for c in cells}
    unknown = Unknown("wall_scale", 0.25, 1.0, 0.5, "x the stated 30 mm")
    group = {"theta": {"wall_scale": 0.5}, "std": {"wall_scale": 0.1}, "pinned": {"wall_scale": True},
             "at_bound": {"wall_scale": False}}
    result = {"gains": "thesis-sim", "costs": {"thesis-sim": 0.009, "thesis-tuned": 0.53},
              "kept": {"bench": (group, [unknown])}}
    shares = [{"scenario": "exp_sine_0.1hz_general", "ours": 0.925, "thesis_bound": 0.022, "within": False}]
    page = tmp_path / "calibration.md"
    page.write_text(f"# Calibration\n\nbefore\n\n{outputs.DOC_START}\nold\n{outputs.DOC_END}\n\nafter\n")
    block = outputs.doc_block("ropeclean calibrate --max-evals 20", "linear", result, cells, ours,
                              outputs.parameter_rows(result), shares)
    outputs.write_doc(page, block)
    text = page.read_text()
    assert text.startswith("# Calibration\n\nbefore\n\n") and text.endswith("\n\nafter\n") and "old" not in text
    rows = [line for line in text.splitlines() if line.startswith("| exp_") or line.startswith("| sim_")]
    assert len(rows) == len(cells) // 2 + 1 and all("+50 % / +50 %" in r for r in rows[:-1])
    assert "**thesis-sim** gains (the cost per candidate: thesis-sim 0.009, thesis-tuned 0.530)" in text
    assert "| wall_scale (x the stated 30 mm) | 0.5 | 0.452–0.553 | 0.25–1 | True | False |" in text
    assert "0 of 16 within 10 %" in text and "| exp_sine_0.1hz_general | 92.5 % | 2.2 % |" in text
    (tmp_path / "plain.md").write_text("# no block\n")
    assert main(["calibrate", "--out", str(tmp_path / "cal"), "--doc", str(tmp_path / "plain.md")]) == 2
    assert "no calibration block" in capsys.readouterr().err
