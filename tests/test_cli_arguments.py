"""sysid refuses arguments that cannot give a fit before any experiment runs (issue 9, item 5)."""

import time

from ropeclean_drake.cli import main


def test_sysid_refuses_bad_arguments_at_once(capsys, tmp_path):
    for argv, needle in ((["--amplitude", "-0.008"], "--amplitude must be a positive"),
                         (["--freqs", "0.4"], "at least 2 distinct frequencies"),
                         (["--freqs", "0.4", "-1"], "positive frequencies"),
                         (["--amplitude", "nan"], "--amplitude must be a positive")):
        start = time.perf_counter()
        assert main(["sysid", "--out", str(tmp_path)] + argv) == 2
        assert time.perf_counter() - start < 1.0          # refused before the experiment ran
        err = capsys.readouterr().err.strip()
        assert needle in err and err.count("\n") == 0, err


def test_sysid_warns_on_non_physical_and_ill_conditioned_fits():
    """The thesis's 6-point 0.1-1.5 Hz experiment with 1 % noise: the free fit is non-physical and
    ill-conditioned, and the warning says which frequencies would pin it; a sweep across the poles
    and the thesis's two-parameter family give no warning."""
    import numpy as np

    from ropeclean_drake.analysis import sysid
    pn = sysid.thesis_nominal_plant()
    rng = np.random.default_rng(0)
    freqs = np.array(sysid.DEFAULT_FREQS_HZ)
    H = pn.frequency_response(freqs) * (1 + 0.01 * (rng.normal(size=6) + 1j * rng.normal(size=6)))
    warnings = sysid.fit_warnings(freqs, H, sysid.fit_two_pole_one_zero(freqs, H))
    assert any(w.startswith("non-physical fit: b1 = -") for w in warnings)
    assert any("ill-conditioned" in w and "poles lie near 3.4 Hz" in w and "add frequencies" in w for w in warnings)
    family = sysid.fit_two_pole_one_zero(freqs, H, fixed=sysid.THESIS_FAMILY)
    assert sysid.fit_warnings(freqs, H, family, fixed=sysid.THESIS_FAMILY) == []
    wide = np.logspace(-1, np.log10(15), 20)
    Hw = pn.frequency_response(wide) * (1 + 0.01 * (rng.normal(size=20) + 1j * rng.normal(size=20)))
    assert sysid.fit_warnings(wide, Hw, sysid.fit_two_pole_one_zero(wide, Hw)) == []
