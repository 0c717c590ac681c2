"""Routh-Hurwitz and the thesis's transfer functions (Sec. 4.1.2, 4.2.1)."""

import numpy as np
import pytest

from ropeclean_drake.analysis import loops
from ropeclean_drake.control import PRESETS


@pytest.mark.parametrize("ke", [1.0, 10.0, 2290.0, 1e5, 1e7])
def test_routh_verdict_matches_numpy_roots_for_the_thesis_gains(ke):
    for gains in PRESETS.values():
        verdict = loops.check_gains(gains, ke)
        assert verdict["stable"] == bool(np.all(np.roots(verdict["polynomial"]).real < 0))


def test_routh_counts_right_half_plane_roots():
    unstable = np.poly([-1.0, 2.0, 3.0 + 1j, 3.0 - 1j])
    v = loops.routh_hurwitz(unstable)
    assert not v["stable"] and v["sign_changes"] == 3
    assert loops.routh_hurwitz(np.poly([-1, -2, -3]))["stable"]


def test_routh_special_cases():
    # zero in the first column: s^4 + s^3 + 2 s^2 + 2 s + 3 has two RHP roots
    v = loops.routh_hurwitz([1, 1, 2, 2, 3])
    assert not v["stable"] and v["sign_changes"] == 2
    # zero row: (s^2 + 1)(s + 1) has roots on the imaginary axis: marginal, not stable
    v = loops.routh_hurwitz(np.polymul([1, 0, 1], [1, 1]))
    assert v["marginal"] and not v["stable"]
    with pytest.raises(ValueError, match="empty"):
        loops.routh_hurwitz([])


def test_thesis_condition_is_sufficient_not_necessary():
    g = PRESETS["thesis-sim"]
    # (4.15) fails at low ke but Lambda is still Hurwitz there: the condition is conservative.
    assert not loops.thesis_sufficient_condition(g, 1.0)
    assert loops.check_gains(g, 1.0)["stable"]


def test_q_filter_shape_and_bad_input():
    for kind in ("butterworth", "binomial"):
        Q = loops.q_filter(2.0, kind)
        assert abs(complex(Q(0)) - 1) < 1e-12
        assert abs(complex(Q(2j * np.pi * 50))) < 0.01
        num, den = Q.num[0][0], Q.den[0][0]
        assert len(den) - len(num) == 3   # relative degree 3
    with pytest.raises(ValueError, match="positive"):
        loops.q_filter(-1.0)
    with pytest.raises(ValueError, match="kind"):
        loops.q_filter(1.0, "chebyshev")
