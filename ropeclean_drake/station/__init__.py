"""Stations: one Diagram per kind behind one port contract (DESIGN.md, "station port contract").

``make_station(StationConfig(kind=...))`` returns a Diagram exporting the ports of
``CONTRACT_PORTS``; the hardware station exports the non-``sim.`` subset. Swapping the
simulated unit for the real one swaps this one sub-diagram and nothing else.
"""

from __future__ import annotations

import importlib

from ..status import Status
from .config import SIMULATED_KINDS, STATION_KINDS, LinearPlantConfig, StationConfig
from .ports import CONTRACT_PORTS, port_signature

__all__ = ["StationConfig", "LinearPlantConfig", "make_station", "CONTRACT_PORTS", "STATION_KINDS",
           "SIMULATED_KINDS", "port_signature", "Status"]


def make_station(config: StationConfig | None = None, meshcat=None):
    """Build the station Diagram for ``config`` (a StationConfig, a YAML path or text).

    ``meshcat``: draw the multibody station's geometry there (Drake's default visualisation)."""
    if config is None:
        config = StationConfig()
    elif not isinstance(config, StationConfig):
        config = StationConfig.from_yaml(config)
    kind = STATION_KINDS[config.kind]     # a known kind: StationConfig checked it
    return importlib.import_module(kind.module_for(config)).make(config, meshcat)
