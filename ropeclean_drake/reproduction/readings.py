"""What the thesis's simulation tables state and what their text leaves free (Sec. 5.2, Tables
5.2-5.4 and 5.6-5.8; 5.5 and 5.9 repeat them).

A *reading* fixes what the text leaves free, the same for every mode and metric of a table: the
Q-filter's cut-off (the text calls 1 to 2 Hz stable, Sec. 4.2.1.3; ``model.loops.admitting_tests``
says which test admits each), the step's rise (unstated), the sampling period T (unstated; the sign
law's chatter, and so the SMC's cells, depend on it), the SMC's constants (the thesis gives no
c, K2 or Ks: its sign law, ``control.smc`` kind ``thesis``, with K2 = c lam T) and the window the
metrics are taken over (from the disturbance, as ours are, or the steady state of a sine). The
*thesis's model* is the linear station with the wall at the plant's input (F = Pn (u_t + w),
Eq. 4.18-4.21), the pads where the command puts them and no sensor noise; the *literal* reading
takes the stations' 1 ms, the upper end of the stated cut-off range, an ideal step and the metrics
from the disturbance.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools

from ..scenarios import load_scenario

MODES = ("ftic", "ftic+dob", "ftic+dob+smc")
METRICS = ("max_min", "std")

# table -> scenario (the scenario's ``thesis`` block holds the printed values)
TABLES = {"5.2": "sim_step_30mm", "5.3": "sim_sine_0.1hz_30mm", "5.4": "sim_sine_0.4hz_30mm",
          "5.6": "sim_step_30mm_brush", "5.7": "sim_sine_0.1hz_30mm_brush", "5.8": "sim_sine_0.4hz_30mm_brush"}

# the wall at the plant's input; the pads at the commanded distances (the exact kinematics: the
# Jacobian at the start pose would bend a 30 mm command by a few per cent, which is ours, not the thesis's)
THESIS_MODEL_STATION = {"contact": {"disturbance": "plant-input"}, "load_cell": {"noise_std": 0.0},
                        "linear": {"kinematics": "exact"}}

CUTOFFS_HZ = (1.0, 1.3, 1.5, 1.65, 2.0)            # within "stable for 1 to 2 Hz"
SWITCHING_GAINS = (2e-3, 5e-3, 10e-3, 20e-3, 30e-3)      # m, Ks of the sign law
RISE_TIMES = (0.0, 0.02)                      # s, the step's rise: ideal, or ours
WINDOWS = ("disturbance", "steady")
SLIDING_LAM = 1.0                             # 1/s: K2 = c lam T with c = 1
PERIOD = 1e-3                                 # s, the stations' control period
# a finer sampling period, on part of the grid (a run there costs about 4 of the others)
FINE_PERIOD, FINE_CUTOFFS_HZ, FINE_SWITCHING_GAINS = 2.5e-4, (1.3, 2.0), (10e-3, 20e-3, 30e-3)


@dataclasses.dataclass(frozen=True)
class Reading:
    """One reading of a table's set-up (module docstring)."""
    cutoff_hz: float = 2.0
    switching_gain: float = 20e-3
    rise_time: float = 0.0
    window: str = "disturbance"
    period: float = PERIOD

    def label(self, step: bool) -> str:
        parts = [f"T {self.period * 1e3:g} ms", f"fc {self.cutoff_hz:g} Hz",
                 f"Ks {self.switching_gain * 1e3:g} mm (c 1, K2 = {SLIDING_LAM:g} T)"]
        if step:
            parts.append("ideal step" if self.rise_time == 0 else f"rise {self.rise_time * 1e3:g} ms")
        parts.append("window from the disturbance" if self.window == "disturbance" else "steady-state window")
        return ", ".join(parts)


LITERAL = Reading()


def readings(step: bool) -> list:
    """Every reading of a table: the grid above at ``PERIOD`` and its part at ``FINE_PERIOD`` (a step
    has no steady state, a sine no rise)."""
    rises, windows = (RISE_TIMES if step else (0.0,)), (("disturbance",) if step else WINDOWS)
    return [Reading(fc, ks, rise, window, period) for period, cutoffs, gains in
            ((PERIOD, CUTOFFS_HZ, SWITCHING_GAINS), (FINE_PERIOD, FINE_CUTOFFS_HZ, FINE_SWITCHING_GAINS))
            for fc, ks, rise, window in itertools.product(cutoffs, gains, rises, windows)]


def run_key(mode: str, reading: Reading, step: bool) -> tuple:
    """The simulation a (mode, reading) needs: the reading's parts that change the run (the window
    does not: both are taken from one run)."""
    return (mode, reading.cutoff_hz if mode != "ftic" else None,
            reading.switching_gain if mode == "ftic+dob+smc" else None, reading.rise_time if step else None,
            reading.period)


def station_overrides(period: float = PERIOD) -> dict:
    """The thesis's model sampled at ``period`` (s)."""
    return {**THESIS_MODEL_STATION, "time_step": period, "control_period": period}


def controller_overrides(mode: str, cutoff_hz, switching_gain, period: float = PERIOD) -> dict:
    """The thesis's controller for a run key: the Q at the cut-off, the SMC's sign law, the period."""
    out = {"control_period": period}
    if cutoff_hz is not None:
        out["dob"] = {"cutoff_hz": cutoff_hz}
    if switching_gain is not None:
        out["smc"] = {"kind": "thesis", "switching_gain": switching_gain, "lam": SLIDING_LAM}
    return out


@functools.lru_cache(maxsize=None)
def printed_values() -> dict:
    """(table, mode, metric) -> the value the thesis prints (the scenarios' ``thesis`` blocks), read
    once: one dict, not to be changed."""
    return {(t, m, k): load_scenario(name).thesis[m][k] for t, name in TABLES.items() for m in MODES for k in METRICS}
