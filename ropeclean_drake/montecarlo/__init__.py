"""Monte-Carlo over what varies on a facade: ``distributions`` (what is drawn, by seed)
and ``run`` (the closed loop per draw, on Dask)."""

from .distributions import Distributions, draw, load_distributions
from .tasks import dask_client, run_draw, run_montecarlo, summarise, write_csv

__all__ = ["Distributions", "draw", "load_distributions", "dask_client", "run_draw", "run_montecarlo",
           "summarise", "write_csv"]
