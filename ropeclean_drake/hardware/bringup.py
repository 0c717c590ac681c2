"""Bring-up of the bench, in CiA 402's order: check each node's identity (and serial number), disable
a drive found enabled, commission and configure it (written and read back, or only verified when
``commissioned``), enable from SWITCH ON DISABLED only, jog each screw away from its home switch
and check the encoder follows, home (Homing Mode) under a travel limit and a timeout before any
position is trusted, seed the set-point from 0x6064 and enter Position Mode, write the software
position limits, move to the start pose at the drives' speed limit and settle, tare. Driven through
the station's bus cycle; every step is announced on ``progress``."""

from __future__ import annotations

import logging
import time

import numpy as np

from ..physics.kinematics import nut_travel
from . import ds402
from .epos2 import HOME_SWITCH_BIT, SWITCH_METHODS, DriveError
from .host_timing import check_host
from .pdo import HOMING_MODE, POSITION_MODE, describe_budget

log = logging.getLogger(__name__)


def check_serials(io):
    """0x1018/4 of each node against ``drives.serial_numbers``: a node answering with another
    node's serial means swapped node switches (left and right exchanged), refused naming both."""
    wanted = io.bench.drives.serial_numbers
    if not wanted:
        return
    found = {drive.node_id: drive.sdo_read(0x1018, 4) for drive in io.drives}
    wrong = {n: s for n, s in found.items() if s != wanted[n]}
    if not wrong:
        return
    owner = {serial: node for node, serial in wanted.items()}
    lines = []
    for node, serial in wrong.items():
        belongs = owner.get(serial)
        lines.append(f"node {node} has serial 0x{serial:08X}, which bench.yaml gives to "
                     f"{'node ' + str(belongs) if belongs else 'no node'} (node {node} should be 0x{wanted[node]:08X})")
    swapped = all(owner.get(s) in wrong for s in wrong.values())
    raise DriveError(("the drives' node ids are swapped: " if swapped else "unexpected drive: ") + "; ".join(lines) +
                     ": set the node switches (or drives.serial_numbers) so that each node is the drive bench.yaml "
                     "names; refusing to start")


def settle(io, target, tolerance: int, seconds: float):
    """Bus cycles until every screw reads within ``tolerance`` counts of ``target`` and has stopped,
    or ``seconds`` have passed: bench time in lock-step; the wall clock on a paced bus, where the
    drives move on their own clock however fast the cycles go."""
    end, last = time.perf_counter() + seconds, None
    for _ in range(int(seconds / io.bench.period) if io.lockstep else 1 << 30):
        io.step(io.last_setpoint)
        now = [s.sample.position for s in io.screws]
        if now == last and all(abs(p - t) <= tolerance for p, t in zip(now, target)):
            return
        last = now
        if not io.lockstep and time.perf_counter() > end:
            return


def jog_away_from_switch(io, hold):
    """Before homing: each screw jogs ``homing.jog`` away from its switch (Position Mode, relative
    to where it stands); the encoder must move the way it was told, and the switch must then read
    inactive. Refuses with the screw named otherwise."""
    b, h = io.bench, io.bench.drives.homing
    sign = SWITCH_METHODS.get(h.method, 1)
    start = [s.sdo_read(0x6064) for s in io.screws]
    for screw, here in zip(io.screws, start):
        screw.write_checked(0x2062, None, here, "position set-point seeded from 0x6064")
    io.last_setpoint = list(start)
    io._cycles(2)                   # the RPDOs in flight hold here too before Position Mode takes them
    for screw in io.screws:
        screw.set_mode(POSITION_MODE)
    target = [c - sign * io.encoder.to_counts(h.jog) for c in start]
    speed = h.speed                 # the homing speed: slow enough to stop within a few mm
    if not io._ramp_to(target, int(h.jog / (speed * b.period)) + 10, speed=speed):
        raise DriveError("the screws did not finish the jog away from their home switches")
    settle(io, target, io.encoder.to_counts(0.0005), seconds=1.0)
    for screw, before in zip(io.screws, start):
        moved = io.encoder.to_metres(screw.sample.position - before)
        wanted = -sign * h.jog
        if moved * wanted <= 0 or abs(moved) < 0.5 * h.jog:
            raise DriveError(f"{screw.name} (node {screw.node_id}): told to jog {wanted * 1e3:+.1f} mm, its encoder "
                             f"moved {moved * 1e3:+.1f} mm: the encoder's polarity (drives.homing.encoder_polarity, "
                             "0x2210/4) or the motor's wiring is reversed; refusing to home")
        if h.method in SWITCH_METHODS and screw.sdo_read(0x2071, 1) & HOME_SWITCH_BIT:
            raise DriveError(f"{screw.name} (node {screw.node_id}): the home switch (digital input {h.switch_input}, "
                             f"active {h.switch_active}) reads active {h.jog * 1e3:.0f} mm away from it: its polarity is "
                             "inverted (drives.homing.switch_active, 0x2071/3) or the nut started beyond the switch "
                             "(move it below the switch); refusing to home")


def home(io, hold):
    """Homing Mode with ``homing.method``: accepted per screw only after the attained bit (12) has
    cleared since the start edge and then bits 12 and 10 are set together (a second bring-up sees
    the last homing's bit for a cycle); stopped when a screw searches beyond ``homing.max_travel``
    or for longer than ``homing.timeout``."""
    b, h = io.bench, io.bench.drives.homing
    for screw in io.screws:
        screw.set_mode(HOMING_MODE)
        screw.controlword = ds402.START_HOMING
    start = [s.sample.position for s in io.screws]
    cleared = [False] * len(io.screws)
    done = [False] * len(io.screws)
    for _ in range(int(h.timeout / b.period)):          # paced cycles (``step``): the timeout is wall time
        io.step(hold(), 0)
        for i, screw in enumerate(io.screws):
            word = screw.sample.statusword
            if word & ds402.HOMING_ERROR:
                raise DriveError(f"{screw.name} (node {screw.node_id}): homing error (method {h.method})")
            screw.hold_controlword()
            if not screw.enabled_by_master:
                raise DriveError(f"{screw.name} (node {screw.node_id}) left operation enabled while homing: "
                                 f"{screw.state.value}")
            if done[i]:
                continue
            cleared[i] = cleared[i] or not word & ds402.HOMING_ATTAINED
            if cleared[i] and word & (ds402.HOMING_ATTAINED | ds402.TARGET_REACHED) == \
                    ds402.HOMING_ATTAINED | ds402.TARGET_REACHED:
                done[i] = True
                continue
            travel = abs(io.encoder.to_metres(screw.sample.position - start[i]))
            if travel > h.max_travel:
                for s in io.screws:
                    s.controlword = ds402.QUICK_STOP
                io._cycles(3, hold())
                raise DriveError(
                    f"{screw.name} (node {screw.node_id}): homing searched {travel * 1e3:.0f} mm (drives.homing."
                    f"max_travel) without the home switch tripping (digital input {h.switch_input}, active "
                    f"{h.switch_active}, method {h.method}): quick-stopped before the end stop; check the switch, "
                    "its wiring and input (0x2070) and polarity (0x2071/3)")
        if all(done):
            io._cycles(2, hold())        # the set-points in flight are referenced ones before Position Mode
            return
    raise DriveError(f"homing not attained within {h.timeout:g} s (method {h.method}): "
                     + ", ".join(f"{s.name} statusword 0x{s.sample.statusword:04X}" for s in io.screws))


def bring_up(io, progress=None) -> np.ndarray:
    """Identity, configure, enable, jog, home, Position Mode, limits, move to the start pose, tare
    (``io``: the station's ``CanIo``); returns the first reading as the station's state vector.
    ``progress(text)`` is told each step (default: the log)."""
    say = progress or (lambda text: log.info("%s", text))
    b, d = io.bench, io.bench.drives
    log.info("%s", describe_budget(io.budget))
    check_serials(io)
    for drive in io.drives:
        say(f"bring-up: {drive.name} (node {drive.node_id})")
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
    say(f"homing: jog {d.homing.jog * 1e3:.0f} mm away from the switches, then method {d.homing.method}")
    jog_away_from_switch(io, hold)
    home(io, hold)
    lo, hi = nut_travel(io.geometry, margin=0.0)
    say("homed: moving to the start pose")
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
    say("at the start pose: settling, the host's timing checked")
    check_host(io, int(0.5 / b.period))                 # settle on the wall (the servo's integrator), paced
    held = list(io.last_setpoint)
    lc = b.load_cells
    if lc.tare:
        samples = []
        for _ in range(20):
            io.step(held, 0)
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
    say("running")
    return np.concatenate([q, v, force, ir, [float(status)]])
