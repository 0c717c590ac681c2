"""The faults the emulated bench can be made to show (``EmulatedBench.inject``), by kind.

``Faults`` is what is wrong now; ``KINDS`` names the episodes of ``realtime.episodes`` and
``fault_for(kind, rng)`` the fault fields each sets.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass
class Faults:
    """What is wrong on the emulated bench now (all off by default)."""

    emcy_node: int | None = None        # node that went to FAULT with ``emcy_code``
    emcy_code: int = 0x8611             # following error
    quick_stop_node: int | None = None  # node that quick-stopped by itself (its quick-stop input)
    heartbeat_lost: set = dataclasses.field(default_factory=set)   # nodes that stopped beating
    drop_probability: float = 0.0       # chance a TPDO / sensor frame is lost
    delay_cycles: int = 0               # TPDOs sent this many SYNCs late
    tpdo_late: float = 0.0              # s of extra latency of every drive TPDO (clock="wall")
    sdo_silent: bool = False            # drives stop answering SDO
    stuck_force: bool = False           # load-cell readings freeze
    force_out_of_range: bool = False    # analog input at its rail
    ir_obstacle: float | None = None    # m: an obstacle this close in front of IR sensor 1
    force_bias_mv: float = 0.0          # added to both load-cell readings (a spike beyond capacity)
    error_frames: int = 0               # this many error frames now (a noisy bus)
    bus_off: bool = False               # the bus goes off: one bus-off error frame, then silence
    obstruction: bool = False           # the nuts are blocked: following error
    home_switch_broken: bool = False    # the home switches never trip (a broken wire)
    home_switch_inverted: bool = False  # the home switches are wired normally closed: active when not pressed
    encoder_inverted: set = dataclasses.field(default_factory=set)   # nodes whose encoder counts against the motor
    reboot_node: int | None = None      # node that restarts now (power dip): boot-up frame, dictionary reset


KINDS = ("lost_frames", "delayed_frames", "sdo_timeout", "emcy", "heartbeat_loss", "bus_off", "error_burst",
         "nan_force", "stuck_force", "overload_reading", "ir_obstacle", "interrupt", "lost_some_frames",
         "drive_quick_stop", "following_error", "master_loss")
REALTIME_ONLY = ("master_loss",)


def fault_for(kind: str, rng) -> dict:
    return {"lost_frames": dict(drop_probability=1.0), "lost_some_frames": dict(drop_probability=float(rng.uniform(0.2, 0.6))),
            "delayed_frames": dict(delay_cycles=int(rng.integers(1, 16))), "emcy": dict(emcy_node=int(rng.choice([1, 2]))),
            "heartbeat_loss": dict(heartbeat_lost={int(rng.choice([1, 2, 3]))}), "bus_off": dict(bus_off=True),
            "error_burst": dict(error_frames=int(rng.integers(10, 40))),
            "drive_quick_stop": dict(quick_stop_node=int(rng.choice([1, 2, 3]))), "following_error": dict(obstruction=True),
            "nan_force": dict(force_out_of_range=True), "stuck_force": dict(stuck_force=True),
            "overload_reading": dict(force_bias_mv=float(rng.uniform(4000, 4900))),
            "ir_obstacle": dict(ir_obstacle=float(rng.uniform(0.10, 0.108)))}.get(kind, {})
