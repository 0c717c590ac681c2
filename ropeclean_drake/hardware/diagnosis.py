"""What is wrong with each drive, in one line for the stop reason and the log: its CiA 402 state
and statusword, its last EMCY, a restart (boot-up frame), a late heartbeat."""

from __future__ import annotations

from . import ds402


def fault_report(io) -> str:
    """Each drive's trouble in one line: its state and statusword, its last EMCY, a restart, a
    late heartbeat; empty when there is none."""
    period, parts = io.bench.period, []
    limit = io.bench.drives.heartbeat_timeout_factor * io.bench.drives.heartbeat_ms * 1e-3
    for drive in io.drives:
        trouble = []
        if drive.rebooted:
            trouble.append("restarted (boot-up frame)")
        if drive.sample.statusword & ds402.FAULT_BIT or (drive.configured and not drive.enabled_by_master
                                                          and drive.state != ds402.State.OPERATION_ENABLED):
            trouble.append(f"{drive.state.value}, statusword 0x{drive.sample.statusword:04X}")
        if drive.emcy:
            code, text = drive.emcy[-1]
            trouble.append(f"EMCY 0x{code:04X} {text}")
        if drive.configured and drive.heartbeat_age(period) > limit:
            trouble.append(f"no heartbeat for {drive.heartbeat_age(period):.2f} s")
        if trouble:
            parts.append(f"{drive.name} (node {drive.node_id}) " + ", ".join(trouble))
    return "; ".join(parts)
