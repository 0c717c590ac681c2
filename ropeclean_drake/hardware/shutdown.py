"""The hardware station's orderly stop (``CanIo.stop``): retract while the drives are enabled, then
quick stop and disable voltage, each confirmed by the statusword after SYNC; the drives' watch on
the master off; NMT pre-operational."""

from __future__ import annotations

import logging

from . import ds402
from .epos2 import DriveError

log = logging.getLogger("ropeclean_drake.hardware.station")


def stop(io, retract_position=None, cycles: int = 200) -> str:
    """Orderly stop: move to ``retract_position`` (nut positions) while the drives are enabled,
    then quick stop and disable voltage, each confirmed by the statusword after SYNC; the drives'
    watch on the master off; NMT pre-operational. Returns (and keeps) a one-line report."""
    period = io.bench.period
    if not any(drive.configured for drive in io.drives):
        io._heart_stop = True
        io.stop_report = "no drive had been configured: nothing to stop"
        return io.stop_report
    if retract_position is not None and all(s.enabled_by_master for s in io.screws):
        io._ramp_to([io.encoder.to_counts(q) for q in retract_position], cycles)
    confirmed = {}
    for word, wanted in ((ds402.QUICK_STOP, (ds402.State.QUICK_STOP_ACTIVE, ds402.State.SWITCH_ON_DISABLED)),
                         (ds402.DISABLE_VOLTAGE, (ds402.State.SWITCH_ON_DISABLED,))):
        for drive in io.drives:
            drive.controlword = word
            drive.enabled_by_master = False
        io.brush_rpm = 0
        ok = io._cycles(max(3, int(0.1 / period)), until=lambda w=wanted: all(
            d.state in w for d in io.drives))
        confirmed[ds402.State(wanted[0]).name.lower()] = ok
    for drive in io.drives:
        if not drive.configured:
            continue
        try:
            drive.sdo_write(0x1016, 1, 0)       # we go quiet now: the drives must not take it as a loss
        except DriveError as err:
            log.warning("%s", err)
        drive.node.nmt.send_command(0x80)
    io._heart_stop = True
    states = ", ".join(f"{d.name} {d.state.value}" for d in io.drives)
    if all(confirmed.values()):
        io.stop_report = f"quick stop then disable confirmed by every drive ({states})"
    else:
        io.stop_report = f"NOT confirmed ({', '.join(k for k, v in confirmed.items() if not v)}): {states}"
        log.error("stop %s", io.stop_report)
    return io.stop_report
