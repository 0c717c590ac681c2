"""The DOB's design (Sec. 4.2.1): the Q filter of Eq. (4.25), its cut-off and kind, and
``DobConfig``, the one description of a DOB that the controller builds and every analysis reads."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import control
import numpy as np

from ..config import ConfigError

Q_COEFFICIENTS = {
    # 1 + a1 x + a2 x^2 + a3 x^3 + a4 x^4 with x = tau s (Eq. 4.25)
    "butterworth": (2.613125929752753, 3.414213562373095, 2.613125929752753, 1.0),
    "binomial": (4.0, 6.0, 4.0, 1.0),
}


def q_filter(fc: float, kind: str = "butterworth") -> control.TransferFunction:
    """Q(s) = (1 + a1 tau s) / (1 + a1 tau s + a2 (tau s)^2 + a3 (tau s)^3 + a4 (tau s)^4), Eq. (4.25).

    Order 4, relative degree 3. The cut-off ``fc`` (Hz) defines the time constant, tau = 1 / (2 pi fc)
    (the thesis's "cut-off frequency"); it is *not* the -3 dB frequency. The numerator's zero makes
    |Q| peak above 1: Butterworth coefficients peak at 2.16 at 0.85 fc and fall to -3 dB at 1.55 fc;
    binomial ones peak at 1.43 at 0.50 fc and fall to -3 dB at 1.33 fc (``q_filter_shape``)."""
    if not (isinstance(fc, (int, float)) and math.isfinite(fc) and fc > 0):
        raise ValueError(f"Q-filter cut-off must be a positive frequency in Hz, got {fc!r}")
    if kind not in Q_COEFFICIENTS:
        raise ValueError(f"Q-filter kind must be one of {sorted(Q_COEFFICIENTS)}, got {kind!r}")
    a1, a2, a3, a4 = Q_COEFFICIENTS[kind]
    tau = 1.0 / (2 * math.pi * fc)
    return control.tf([a1 * tau, 1.0], [a4 * tau ** 4, a3 * tau ** 3, a2 * tau ** 2, a1 * tau, 1.0])


def q_filter_shape(fc: float, kind: str = "butterworth") -> dict:
    """Peak |Q| and where it is, and the -3 dB frequency, in Hz, of ``q_filter(fc, kind)``."""
    Q = q_filter(fc, kind)
    f = np.logspace(-3, 2, 20001) * fc
    mag = np.abs(Q(2j * math.pi * f))
    i = int(np.argmax(mag))
    return {"peak": float(mag[i]), "peak_hz": float(f[i]),
            "minus_3db_hz": float(f[np.nonzero(mag >= 1 / math.sqrt(2))[0][-1]])}


@dataclasses.dataclass
class DobConfig:
    """Q-filter cut-off (Hz: tau = 1/(2 pi fc), see ``q_filter``) and kind, the estimate's bound, and
    the whole sampling periods between the applied command and the force sample.

    The default cut-off, 1.3 Hz, is the largest round value that the whole-loop small-gain test
    ||W2 T'||_inf < 1 (Eq. 4.46) certifies for every preset with Butterworth coefficients (the
    limits are 1.35 Hz for thesis-sim, 1.66 Hz for thesis-tuned); the thesis used 1-2 Hz.
    """

    cutoff_hz: float = 1.3
    kind: Literal["butterworth", "binomial"] = "butterworth"
    max_estimate: float = 0.10   # m: |d_hat| bound, the platform's adjusting range (Sec. 5.1)
    delay_steps: int = 2

    def __post_init__(self):
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, int) or not 0 <= self.delay_steps <= 50:
            raise ConfigError(f"dob.delay_steps must be a whole number of periods in [0, 50], got {self.delay_steps!r}")
        if not self.cutoff_hz > 0:
            raise ConfigError(f"dob.cutoff_hz must be positive, got {self.cutoff_hz}")
        if self.kind not in Q_COEFFICIENTS:
            raise ConfigError(f"dob.kind must be one of {sorted(Q_COEFFICIENTS)}")
        if not self.max_estimate > 0:
            raise ConfigError(f"dob.max_estimate must be positive, got {self.max_estimate}")
