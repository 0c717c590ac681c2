"""Codes on ``station.status`` and ``controller.status`` (0 = ok), shared by every station, the
controller and the safety supervisor."""

from __future__ import annotations

import enum


class Status(enum.IntFlag):
    OK = 0
    DRIVE_FAULT = 1        # EPOS2 in FAULT, EMCY received
    STALE_SENSOR = 2       # a sensor sample older than allowed
    LIMIT = 4              # nut travel / stroke / angle limit
    OVERLOAD = 8           # contact force above the limit or the load cell's capacity
    NONFINITE = 16         # NaN or infinite measurement or command
    COMMUNICATION = 32     # heartbeat loss, SDO timeout, bus-off / error-passive
    OBSTACLE = 64          # IR obstacle or near-collision
    OPERATOR_OFF = 128     # cleaning switched off by the operator

    @staticmethod
    def describe(code: int) -> str:
        if int(code) == 0:
            return "ok"
        return "|".join(flag.name.lower() for flag in Status if flag and int(code) & flag)
