"""Calibration of the bench's unknowns to the thesis's FTIC cells, and prediction of the rest (issue 15)."""

from .cells import CLAIMS, Cell, table_cells
from .fit import BENCH_GAINS, UNKNOWNS, calibrate, fit_group, predict

__all__ = ["CLAIMS", "Cell", "table_cells", "BENCH_GAINS", "UNKNOWNS", "calibrate", "fit_group", "predict"]
