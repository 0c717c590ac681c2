"""The thesis's table cells a calibration fits and predicts, and the claims it checks.

- Fitted: the **FTIC** cells (max-min and STD) of Table 5.10 (the bench: 0.1 and 0.4 Hz, 30 mm
  sines x the general, spiral and V brushes) and of Tables 5.2 and 5.6 (the simulated 30 mm step,
  without and with the brush).
- Predicted, with nothing fitted to them: the FTIC+DOB and FTIC+DOB+SMC cells of the same tables,
  and Tables 5.11 (the bench's 50 mm step) and 5.12 (its +-3.5 deg wall angle), every mode.

The claims are the thesis's own percentages, computed as it computes them (checked against its
numbers in ``tests/test_calibration.py``): the DOB's and the SMC's cuts of the mean max-min and
STD over the six rows of Table 5.10 (58 %, 66 %; 65 %, 71 %, Sec. 5.2), and the SMC's cut of the
simulated step's STD against FTIC+DOB (Table 5.2: 17.29 -> 6.51 N, 62 %).
"""

from __future__ import annotations

import dataclasses

from ..scenarios import load_scenario

BRUSHES = ("general", "spiral", "v")
BENCH_SINES = {b: (f"exp_sine_0.1hz_{b}", f"exp_sine_0.4hz_{b}") for b in BRUSHES}   # Table 5.10
SIM_STEPS = ("sim_step_30mm", "sim_step_30mm_brush")                              # Tables 5.2, 5.6
BENCH_OTHERS = ("exp_step_50mm", "exp_angle_3.5deg")                              # Tables 5.11, 5.12
METRICS = ("max_min", "std")
FIT_MODE = "ftic"


@dataclasses.dataclass(frozen=True)
class Cell:
    """One number of a thesis table: ``role`` is ``fit`` or ``predict``."""

    scenario: str
    mode: str
    metric: str
    thesis: float
    role: str

    @property
    def key(self) -> tuple:
        return (self.scenario, self.mode, self.metric)


def table_cells() -> list[Cell]:
    """Every cell of Tables 5.2, 5.6, 5.10, 5.11 and 5.12, from the scenarios' ``thesis`` values;
    the FTIC cells of Tables 5.2, 5.6 and 5.10 are fitted, the rest predicted."""
    fitted = {s for pair in BENCH_SINES.values() for s in pair} | set(SIM_STEPS)
    cells = []
    for name in [s for pair in BENCH_SINES.values() for s in pair] + list(SIM_STEPS) + list(BENCH_OTHERS):
        for mode, values in load_scenario(name).thesis.items():
            for metric in METRICS:
                role = "fit" if name in fitted and mode == FIT_MODE else "predict"
                cells.append(Cell(name, mode, metric, float(values[metric]), role))
    return cells


@dataclasses.dataclass(frozen=True)
class Claim:
    """``1 - mean(to) / mean(frm)`` of ``metric`` over ``scenarios``: the thesis says ``percent``."""

    name: str
    scenarios: tuple
    metric: str
    frm: str
    to: str
    percent: float

    def cut(self, values: dict) -> float:
        """The cut (%) in ``values`` {(scenario, mode, metric): number}."""
        a = [values[(s, self.frm, self.metric)] for s in self.scenarios]
        b = [values[(s, self.to, self.metric)] for s in self.scenarios]
        return 100.0 * (1.0 - sum(b) / sum(a))


_TABLE_5_10 = tuple(s for f in ("0.1", "0.4") for s in (f"exp_sine_{f}hz_{b}" for b in BRUSHES))
CLAIMS = (
    Claim("the DOB cuts the bench's max-min (Table 5.10)", _TABLE_5_10, "max_min", "ftic", "ftic+dob", 58.0),
    Claim("the DOB cuts the bench's STD (Table 5.10)", _TABLE_5_10, "std", "ftic", "ftic+dob", 66.0),
    Claim("DOB+SMC cut the bench's max-min (Table 5.10)", _TABLE_5_10, "max_min", "ftic", "ftic+dob+smc", 65.0),
    Claim("DOB+SMC cut the bench's STD (Table 5.10)", _TABLE_5_10, "std", "ftic", "ftic+dob+smc", 71.0),
    Claim("the SMC cuts the simulated step's STD (Table 5.2)", ("sim_step_30mm",), "std", "ftic+dob",
          "ftic+dob+smc", 62.0),
)
CLAIM_TOLERANCE = 10.0   # percentage points: a claim is reproduced when our cut is this close to the thesis's

# The thesis's simulated sines without and with its 3 mm, 100 rpm brush (Tables 5.3 / 5.7, 5.4 / 5.8)
SIM_BRUSH_PAIRS = (("sim_sine_0.1hz_30mm", "sim_sine_0.1hz_30mm_brush"),
                   ("sim_sine_0.4hz_30mm", "sim_sine_0.4hz_30mm_brush"))


def thesis_dob_brush_gain() -> float:
    """How much the thesis's own DOB amplifies its simulated brush: the STD the brush adds under
    FTIC+DOB over the STD it adds under FTIC, each sqrt(STD_with^2 - STD_without^2) (the brush
    independent of the wall); the smaller over the two frequencies (1.82 at 0.1 Hz, 2.02 at 0.4 Hz)."""

    def added(pair, mode):
        without, with_brush = (load_scenario(s).thesis[mode]["std"] for s in pair)
        return (with_brush ** 2 - without ** 2) ** 0.5
    return min(added(pair, "ftic+dob") / added(pair, "ftic") for pair in SIM_BRUSH_PAIRS)


def thesis_brush_share_bounds() -> dict:
    """{bench sine: the largest share of its FTIC variance its brush can have}: under FTIC+DOB the
    brush's ripple is at least ``thesis_dob_brush_gain`` x its ripple under FTIC, and cannot exceed
    the STD the thesis read there (Table 5.10)."""
    gain = thesis_dob_brush_gain()
    out = {}
    for scenario in (s for pair in BENCH_SINES.values() for s in pair):
        thesis = load_scenario(scenario).thesis
        out[scenario] = min(1.0, (thesis["ftic+dob"]["std"] / gain) ** 2 / thesis[FIT_MODE]["std"] ** 2)
    return out
