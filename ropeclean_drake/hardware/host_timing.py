"""Whether this host holds the control period: ``check_host`` runs the settling at the start pose
paced as the run will be, and stops the bring-up (``HostTooSlow``) when too many cycles were late
or the master's heartbeat went quiet for half the drives' consumer time."""

from __future__ import annotations

import os
import time

from .epos2 import DriveError

SLOW_HOST_SHARE = 0.2                  # share of the paced cycles before the run that may miss their deadline
WHAT_TO_TRY = "try --fast (emulated bench, lock-step), a lower --rate, or a core of its own (taskset -c 1, isolcpus)"
HEARTBEAT_LOST = 0x8130                # EMCY: CAN life guard / heartbeat (a drive missed the master)


class HostTooSlow(DriveError):
    """The host cannot hold the control period (``check_host``): stopped before the run."""


def judged(io) -> bool:
    """Timing is judged on a paced bus only; lock-step runs as fast as its peer answers."""
    return not io.lockstep


def paced_cycles(io, n: int) -> float:
    """``n`` bus cycles holding the last set-points, paced at the control period as the run paces
    them; the share more than one period late (lock-step: as fast as the peer answers, not judged)."""
    if not judged(io):
        io._cycles(n)
        return 0.0
    period, missed = io.bench.period, 0
    if io.pipelined:
        io.send_sync(io.last_setpoint, io.brush_rpm or 0)
    deadline = time.perf_counter()
    for _ in range(n):
        deadline += period
        io.run_cycle(io.last_setpoint, io.brush_rpm or 0)
        late = time.perf_counter() - deadline
        missed += late > period
        if late < 0:
            time.sleep(-late)
    if io.pipelined:
        io.collect(io.pipelined_wait)
    return missed / max(n, 1)


def check_host(io, n: int):
    """At the start pose, before the run: ``n`` paced cycles; ``HostTooSlow`` when more than
    ``SLOW_HOST_SHARE`` of them missed their deadline or the master's heartbeat went out later
    than half the drives' consumer time (they would quick-stop by themselves)."""
    io.heartbeat_gap = 0.0
    missed = paced_cycles(io, n)
    consumer = io.bench.drives.consumer_heartbeat_ms * 1e-3
    if not judged(io) or (missed <= SLOW_HOST_SHARE and io.heartbeat_gap <= 0.5 * consumer):
        return
    load = os.getloadavg()[0]
    raise HostTooSlow(
        f"this host cannot hold {io.bench.control_rate:g} Hz: {missed:.0%} of {n} paced cycles at the start "
        f"pose missed their deadline and the master's heartbeat went out up to {io.heartbeat_gap * 1e3:.0f} ms "
        f"apart (the drives quick-stop after {consumer * 1e3:.0f} ms), at a load average of {load:.1f} on "
        f"{os.cpu_count()} cores; stopped before the run; {WHAT_TO_TRY}")


def explain(io, err: DriveError) -> DriveError:
    """A bring-up error on a paced bus is the host's slowness (``HostTooSlow`` saying so) when the
    master's heartbeat went quiet for more than half the drives' consumer time, or when the drives
    lost it (EMCY 0x8130) while emulated in this process, whose interpreter they share; else ``err``."""
    consumer = io.bench.drives.consumer_heartbeat_ms * 1e-3
    lost = any(code == HEARTBEAT_LOST for drive in io.drives for code, _ in drive.emcy)
    starved = io.heartbeat_gap > 0.5 * consumer
    if not judged(io) or isinstance(err, HostTooSlow) or not (starved or (lost and io.peer is not None)):
        return err
    what = "the drives lost the master's heartbeat (EMCY 0x8130) and " if lost else ""
    return HostTooSlow(
        f"this host cannot hold {io.bench.control_rate:g} Hz: during bring-up {what}the master's heartbeat went out "
        f"up to {io.heartbeat_gap * 1e3:.0f} ms apart (the drives quick-stop after {consumer * 1e3:.0f} ms), at a load "
        f"average of {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, and bring-up failed: {err}; {WHAT_TO_TRY}")
