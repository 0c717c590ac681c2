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
