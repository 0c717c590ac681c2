"""Stations: one Diagram per kind behind one port contract (DESIGN.md, "station port contract").

``make_station(StationConfig(kind=...))`` returns a Diagram exporting the ports of
``CONTRACT_PORTS``; the hardware station exports the non-``sim.`` subset. Swapping the
simulated unit for the real one swaps this one sub-diagram and nothing else.
"""

from __future__ import annotations

from .config import LinearPlantConfig, StationConfig
from .ports import CONTRACT_PORTS, HARDWARE_PORTS, port_signature
from .status import Status

__all__ = ["StationConfig", "LinearPlantConfig", "make_station", "CONTRACT_PORTS", "HARDWARE_PORTS",
           "port_signature", "Status"]


def make_station(config: StationConfig | None = None, meshcat=None):
    """Build the station Diagram for ``config`` (a StationConfig, a YAML path or text).

    ``meshcat``: draw the multibody station's geometry there (Drake's default visualisation)."""
    if config is None:
        config = StationConfig()
    elif not isinstance(config, StationConfig):
        config = StationConfig.from_yaml(config)
    if meshcat is not None and config.kind != "multibody":
        raise ValueError(f"Meshcat shows the multibody station's geometry; the {config.kind} station has none")
    if config.kind == "multibody":
        from .multibody import build_multibody_station
        return build_multibody_station(config, meshcat)[0]
    if config.kind == "linear":
        from .linear import build_linear_station
        return build_linear_station(config)
    if config.kind == "hardware":
        from .hardware import build_hardware_station
        return build_hardware_station(config)
    raise ValueError(f"unknown station kind {config.kind!r}")
