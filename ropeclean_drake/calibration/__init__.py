"""Calibration of the bench's unknowns to the thesis's FTIC cells, and prediction of the rest."""

from .cells import CLAIMS, Cell, table_cells
from .fit import BENCH_GAINS, all_unknowns, calibrate, fit_group, predict

__all__ = ["CLAIMS", "Cell", "table_cells", "BENCH_GAINS", "UNKNOWNS", "all_unknowns", "calibrate", "fit_group", "predict"]


def __getattr__(name):   # ``UNKNOWNS`` read when asked for (``fit.all_unknowns``), not at import
    if name == "UNKNOWNS":
        return all_unknowns()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
