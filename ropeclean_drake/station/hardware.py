"""The hardware station (EPOS2 drives and sensors on CAN): see ``ropeclean_drake.hardware.station``."""

from ..hardware.station import build_hardware_station

__all__ = ["build_hardware_station"]
