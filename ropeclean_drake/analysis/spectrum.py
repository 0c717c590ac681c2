"""Spectrum of a platform-wall distance log (thesis Sec. 5.1.1, Figs. 5.2-5.4), and a generator of
realistic logs.

``amplitude_spectrum``: one-sided amplitude spectrum (detrended, windowed, amplitude-corrected so
a sine of amplitude A shows a peak of A). ``energy_share_below`` / ``frequency_for_share``: the
cumulative share of the signal's energy (power spectrum) below a frequency: the thesis's "more
than 90 % below 0.4 Hz". ``climbing_log``: the platform climbing at 9 m/min over obstacles of 15,
30, 40 and 110 mm, as a distance log usable as a ``log`` disturbance.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.signal


@dataclasses.dataclass
class Spectrum:
    freqs_hz: np.ndarray
    amplitude: np.ndarray    # one-sided amplitude (units of the signal)
    power: np.ndarray        # one-sided power per bin (units^2)

    def energy_share_below(self, f_hz: float) -> float:
        total = self.power[1:].sum()
        return float(self.power[1:][self.freqs_hz[1:] <= f_hz].sum() / total) if total > 0 else float("nan")

    def frequency_for_share(self, share: float) -> float:
        cumulative = np.cumsum(self.power[1:]) / self.power[1:].sum()
        return float(self.freqs_hz[1:][np.searchsorted(cumulative, share)])

    def peaks(self, n: int = 3, min_separation_hz: float = 0.02):
        """The ``n`` largest local maxima (frequency, amplitude), apart by ``min_separation_hz``."""
        df = self.freqs_hz[1] - self.freqs_hz[0]
        idx, _ = scipy.signal.find_peaks(self.amplitude, distance=max(1, int(min_separation_hz / df)))
        idx = idx[np.argsort(self.amplitude[idx])[::-1][:n]]
        return [(float(self.freqs_hz[i]), float(self.amplitude[i])) for i in sorted(idx)]


def check_log(t, x, name: str = "log"):
    t, x = np.asarray(t, float), np.asarray(x, float)
    if t.ndim != 1 or t.shape != x.shape or t.size < 8:
        raise ValueError(f"{name}: need matching 1-D time and value arrays of at least 8 samples")
    bad = ~np.isfinite(t) | ~np.isfinite(x)
    if bad.any():
        raise ValueError(f"{name}: NaN or infinite value at sample {int(np.argmax(bad))}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError(f"{name}: time is not strictly increasing at sample {int(np.argmax(dt <= 0)) + 1}")
    if np.max(np.abs(dt - dt.mean())) > 0.01 * dt.mean():
        raise ValueError(f"{name}: samples are not evenly spaced (dt from {dt.min():.4g} to {dt.max():.4g} s); "
                         "resample first")
    return t, x


def amplitude_spectrum(t, x, window: str = "hann", detrend: str = "linear") -> Spectrum:
    """One-sided amplitude spectrum of an evenly sampled log (see module docstring)."""
    t, x = check_log(t, x)
    if detrend not in ("linear", "constant", "none"):
        raise ValueError(f"detrend must be linear, constant or none, got {detrend!r}")
    y = scipy.signal.detrend(x, type=detrend) if detrend != "none" else x - 0.0
    w = scipy.signal.get_window(window, y.size) if window not in ("none", "boxcar", "rect") else np.ones(y.size)
    dt = float(np.mean(np.diff(t)))
    X = np.fft.rfft(y * w)
    amp = np.abs(X) / w.sum()
    amp[1:] *= 2.0
    if y.size % 2 == 0:
        amp[-1] /= 2.0
    power = np.abs(X) ** 2
    power[1:] *= 2.0
    return Spectrum(np.fft.rfftfreq(y.size, dt), amp, power)


def climbing_log(duration: float = 120.0, dt: float = 0.01, speed: float = 0.15,
                 obstacles=((3.0, 0.015), (7.0, 0.030), (11.0, 0.040), (15.0, 0.110)),
                 platform_length: float = 0.8, climb_length: float = 0.4, waviness: float = 0.002,
                 noise: float = 0.0005, seed: int = 1):
    """(t, distance change in m) of the platform climbing at ``speed`` (9 m/min) over obstacles.

    Each obstacle (position along the wall in m, height in m) lifts the platform as its front
    and rear tracks pass over it: a smooth rise and fall of the obstacle's height over the time
    the tracks take to cross (``climb_length`` / speed; the triangular tracks roll up an edge
    over about 0.4 m), twice (front, then rear track). A slow waviness of the facade and sensor
    noise are added. With the defaults over 99 % of the energy lies below 0.4 Hz (the thesis
    measured "more than 90 %", Sec. 5.1.1); the shape is a model, not a measurement.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, dt)
    s = speed * t
    x = np.zeros_like(t)
    ramp = climb_length
    for pos, height in obstacles:
        for offset, share in ((0.0, 1.0), (platform_length, 0.6)):
            u = (s - pos - offset) / ramp
            bump = np.where((u > 0) & (u < 2), 0.5 * (1 - np.cos(math.pi * np.clip(u, 0, 2))), 0.0)
            x += share * height * bump
    x += waviness * np.sin(2 * math.pi * s / 3.0) + noise * rng.standard_normal(t.size)
    return t, x
