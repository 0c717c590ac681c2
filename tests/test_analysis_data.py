"""System identification, spectra and Taguchi analysis (Sec. 4.2.1.1, 5.1, 2.3) on known data."""

import math

import numpy as np
import pytest

from ropeclean_drake.analysis import spectrum, sysid, taguchi
from ropeclean_drake.config import ConfigError


def noisy(model, f, level, seed):
    rng = np.random.default_rng(seed)
    H = model.frequency_response(f)
    return H * (1 + level * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / math.sqrt(2))


def test_fitter_recovers_a_known_plant_from_noisy_data():
    """1 % noise, 120 points over 0.05-20 Hz (spanning the poles): every coefficient within 2 %
    for every one of 20 noise draws (the thesis's own 6 points below the poles cannot do this:
    examples/sysid_fit.py)."""
    truth = sysid.TwoPoleOneZero(b1=40e3, b0=9e5, a1=28.0, a0=500.0)
    f = np.logspace(np.log10(0.05), np.log10(20), 120)
    for seed in range(20):
        fit = sysid.fit_two_pole_one_zero(f, noisy(truth, f, 0.01, seed=seed))
        for name in sysid.COEFFICIENTS:
            assert getattr(fit, name) == pytest.approx(getattr(truth, name), rel=0.02), (seed, name)
    exact = sysid.fit_two_pole_one_zero(f[:8], truth.frequency_response(f[:8]))
    assert exact.a0 == pytest.approx(truth.a0, rel=1e-9)


def test_fitter_takes_out_a_known_delay_and_holds_fixed_coefficients():
    pn = sysid.thesis_nominal_plant()
    f = np.array(sysid.DEFAULT_FREQS_HZ)
    delayed = pn.frequency_response(f) * np.exp(-2j * math.pi * f * 0.0025)
    fit = sysid.fit_two_pole_one_zero(f, delayed, delay=0.0025, fixed=sysid.THESIS_FAMILY)
    assert fit.a1 == pn.a1 and fit.b0 == pn.b0
    assert fit.b1 == pytest.approx(pn.b1, rel=1e-6) and fit.a0 == pytest.approx(pn.a0, rel=1e-9)
    with pytest.raises(ValueError, match="fixed coefficients"):
        sysid.fit_two_pole_one_zero(f, delayed, fixed={"c0": 1.0})


def test_bands_and_uncertainty_weight_bound_the_spread():
    pn = sysid.thesis_nominal_plant()
    models = [sysid.TwoPoleOneZero(pn.b1 * s1, pn.b0, pn.a1, pn.a0 * s2) for s1 in (0.0, 1.0, 2.0) for s2 in (0.98, 1.02)]
    bands = sysid.coefficient_bands(models)
    assert bands["b1"]["half_width"] == pytest.approx(1.0) and bands["a0"]["half_width"] == pytest.approx(0.02)
    W2 = sysid.fit_uncertainty_weight(models, pn)
    w = np.logspace(-2, 3, 300)
    assert np.all(np.abs(W2(1j * w)) >= sysid.relative_deviation(models, pn, w) * (1 - 1e-6))


def test_bench_log_identification_and_errors(tmp_path):
    pn = sysid.thesis_nominal_plant()
    t = np.arange(0, 40, 0.001)
    u = 0.008 * (np.sin(2 * math.pi * 0.2 * t) + np.sin(2 * math.pi * 1.0 * t))
    # the force a Pn plant answers with (steady state, the two sines superposed)
    y = 30 + sum(0.008 * abs(pn.frequency_response(f)) * np.sin(2 * math.pi * f * t + np.angle(pn.frequency_response(f)))
                 for f in (0.2, 1.0))
    log = tmp_path / "bench.csv"
    np.savetxt(log, np.column_stack([t, u, y]), delimiter=",", header="time,command_1,force_1", comments="")
    tt, cmd, force = sysid.load_bench_log(log)
    fr = sysid.response_from_log(tt, cmd, force, [0.2, 1.0])
    assert np.allclose(fr.response, pn.frequency_response([0.2, 1.0]), rtol=1e-3)
    with pytest.raises(ValueError, match="fewer than 3 periods at \\[0.05\\]"):
        sysid.response_from_log(tt, cmd, force, [0.05])
    cases = {"missing column\\(s\\) \\['force_1'\\]": "time,command_1\n0,1\n",
             "NaN or infinite force on line 3": "time,command_1,force_1\n0,0,1\n0.1,0,nan\n",
             "not strictly increasing": "time,command_1,force_1\n" + "".join(f"{0.1 * (i % 9)},0,1\n" for i in range(20))}
    for message, text in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ValueError, match=message):
            sysid.load_bench_log(bad)


def test_spectrum_finds_known_content():
    dt = 0.01
    t = np.arange(0, 200, dt)
    rng = np.random.default_rng(2)
    x = 0.030 * np.sin(2 * math.pi * 0.05 * t) + 0.010 * np.sin(2 * math.pi * 0.3 * t) + 0.001 * rng.standard_normal(t.size)
    spec = spectrum.amplitude_spectrum(t, x, detrend="constant")
    (f1, a1), (f2, a2) = spec.peaks(2)
    assert f1 == pytest.approx(0.05, abs=0.006) and a1 == pytest.approx(0.030, rel=0.05)
    assert f2 == pytest.approx(0.3, abs=0.006) and a2 == pytest.approx(0.010, rel=0.05)
    # energy split: 0.03^2 : 0.01^2 = 90 % : 10 % (plus the small noise)
    assert spec.energy_share_below(0.1) == pytest.approx(0.9, abs=0.01)
    assert spec.energy_share_below(0.4) > 0.99
    t_log, x_log = spectrum.climbing_log()
    assert spectrum.amplitude_spectrum(t_log, x_log).energy_share_below(0.4) > 0.9   # Sec. 5.1.1


def test_spectrum_rejects_bad_logs():
    t = np.arange(0, 10, 0.01)
    x = np.sin(t)
    x_nan = x.copy(); x_nan[5] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite value at sample 5"):
        spectrum.amplitude_spectrum(t, x_nan)
    with pytest.raises(ValueError, match="not strictly increasing"):
        spectrum.amplitude_spectrum(t[::-1], x)
    with pytest.raises(ValueError, match="evenly spaced"):
        spectrum.amplitude_spectrum(np.cumsum(np.r_[0, np.full(99, 0.01), np.full(900, 0.02)]), x)


def test_table_2_2_sn_ratios_and_levels():
    result = taguchi.analyse(taguchi.load_runs())
    complete = [r for r in result["runs"] if r["complete"]]
    assert len(complete) == 7       # runs 2 and 7 are printed with 12 and 8 readings
    for r in complete:
        assert r["sn"] == pytest.approx(r["sn_printed"], abs=0.1), r["run"]
        assert r["sn"] - r["sn_eq_2_1_as_printed"] == pytest.approx(10.0)   # Eq. (2.1) omits 1/n
    # Contact force dominates; B2 and B3 differ by ~0.02 dB as the thesis says (printed S/N).
    assert max(result["shares_percent"], key=lambda k: result["shares_percent"][k]) == "B"
    printed = result["level_means_printed"]["B"]
    assert abs(printed[3] - printed[2]) < 0.03
    assert result["optimum_printed"]["B"] == 3 == result["thesis_optimum"]["B"]
    # the table itself favours level 2 of A and C, not the thesis's stated A3 and C1
    assert result["optimum_printed"]["A"] == 2 and result["optimum_printed"]["C"] == 2


def test_taguchi_bad_data(tmp_path):
    bad = tmp_path / "t.csv"
    bad.write_text("run,A,B,after_1,after_2\n1,1,1,80,81\n")
    with pytest.raises(ConfigError, match=r"missing column\(s\) \['C'\]"):
        taguchi.load_runs(bad)
    bad.write_text("run,A,B,C,after_1,after_2\n1,1,4,1,80,81\n")
    with pytest.raises(ConfigError, match="levels must be 1, 2 or 3"):
        taguchi.load_runs(bad)
    assert taguchi.l9_array().shape == (9, 4)


def test_data_commands_run(tmp_path, capsys):
    from ropeclean_drake.cli import main
    log = tmp_path / "climb.csv"
    assert main(["spectrum", str(log), "--generate", "--duration", "60", "--out", str(tmp_path)]) == 0
    assert main(["taguchi", "--out", str(tmp_path)]) == 0
    assert main(["sysid", "--station", "linear", "--thesis-family", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "energy below 0.4 Hz" in out and "optimum from the data" in out and "inside" in out
    for name in ("spectrum.png", "taguchi.png", "sysid.png"):
        assert (tmp_path / name).stat().st_size > 10000
    assert main(["spectrum", str(tmp_path / "missing.csv")]) == 2
