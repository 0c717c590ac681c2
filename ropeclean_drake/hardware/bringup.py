"""Bring-up of the bench, in CiA 402's order: configure each drive (written and read back), enable
from SWITCH ON DISABLED only, home the screws (Homing Mode) before any position is trusted, seed the
set-point from 0x6064 and enter Position Mode, write the software position limits, move to the
start pose at the drives' speed limit and settle, tare. Driven through the station's bus cycle."""

from __future__ import annotations

import logging

import numpy as np

from ..physics.kinematics import nut_travel
from . import ds402
from .epos2 import DriveError
from .pdo import POSITION_MODE, describe_budget

log = logging.getLogger(__name__)


def bring_up(io) -> np.ndarray:
    """Configure, enable, home, Position Mode, limits, move to the start pose, tare (``io``: the
    station's ``CanIo``); returns the first reading as the station's state vector."""
    b, d = io.bench, io.bench.drives
    log.info("%s", describe_budget(io.budget))
    for drive in io.drives:
        drive.configure(io.encoder, d.identity, b.limits.max_nut_speed)
    for drive in io.drives:
        drive.controlword = ds402.SHUTDOWN
    io.brush_rpm = 0
    # the set-point each enabled screw holds is its own position until it is referenced
    hold = lambda: [s.sample.position for s in io.screws]   # noqa: E731
    io._cycles(2, [0, 0])
    enable = int(0.5 / b.period)
    if not io._cycles(enable, until=lambda: all([drive.enable_step() for drive in io.drives])):
        raise DriveError("drives not enabled within 0.5 s: " +
                         ", ".join(f"{x.name} {x.state.value}" for x in io.drives))
    for screw in io.screws:
        screw.controlword = ds402.START_HOMING
    homed = lambda: all(s.sample.statusword & ds402.HOMING_ATTAINED for s in io.screws)  # noqa: E731
    cycles = int(d.homing.timeout / b.period)
    for _ in range(cycles):
        io.exchange(hold(), 0, timeout=io._bring_up_wait)
        for screw in io.screws:
            if screw.sample.statusword & ds402.HOMING_ERROR:
                raise DriveError(f"{screw.name} (node {screw.node_id}): homing error (method {d.homing.method})")
            screw.hold_controlword()
            if not screw.enabled_by_master:
                raise DriveError(f"{screw.name} (node {screw.node_id}) left operation enabled while homing: "
                                 f"{screw.state.value}")
        if homed():
            break
    else:
        raise DriveError(f"homing not attained within {d.homing.timeout:g} s (method {d.homing.method}): "
                         + ", ".join(f"{s.name} statusword 0x{s.sample.statusword:04X}" for s in io.screws))
    lo, hi = nut_travel(io.geometry, margin=0.0)
    for i, screw in enumerate(io.screws):
        screw.controlword = ds402.ENABLE_OPERATION
        here = screw.sdo_read(0x6064)                      # the referenced position: seed the set-point
        screw.write_checked(0x2062, None, here, "position set-point seeded from 0x6064")
        screw.setpoint = here
        screw.set_mode(POSITION_MODE)
        screw.write_checked(0x607D, 1, io.encoder.to_counts(lo[i]), "software position limit (min)")
        screw.write_checked(0x607D, 2, io.encoder.to_counts(hi[i]), "software position limit (max)")
    io.last_setpoint = [s.setpoint for s in io.screws]
    io._cycles(2)
    target = [io.encoder.to_counts(q) for q in io.initial_position]
    if not io._ramp_to(target, int(2.0 * max(hi - lo) / (b.limits.max_nut_speed * b.period)) + 10):
        raise DriveError("the screws did not reach the start pose")
    io._cycles(int(0.5 / b.period))                     # settle on the wall (the servo's integrator)
    held = list(io.last_setpoint)
    lc = b.load_cells
    if lc.tare:
        samples = []
        for _ in range(20):
            io.exchange(held, 0, timeout=io._bring_up_wait)
            samples.append([s.sample.analog[0] for s in io.screws])
        io.offset_mv = np.mean(samples, axis=0)
    else:
        io.offset_mv = np.asarray(lc.offset_mv, float)
    io.last_position = None
    if io.peer is not None:
        io.peer.start_wall()
    q, v, force, ir, status = io._read(fresh=True)
    if io.pipelined:            # the first cycle collects the answer to this SYNC
        io.send_sync(held, io.brush_rpm or 0)
    return np.concatenate([q, v, force, ir, [float(status)]])
