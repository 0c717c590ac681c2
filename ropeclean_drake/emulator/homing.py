"""The emulated EPOS2's Homing Mode: its home switch as the drive sees it through 0x2070/0x2071,
the search and the edge, the reference it then takes (0x2081)."""

from __future__ import annotations

from ..hardware import ds402

HOME_SWITCH_FUNCTION, HOME_SWITCH_BIT = 2, 0x0004


def switch_active(drive) -> bool:
    """The home-switch function as the drive sees it: the switch is pressed over the stroke
    beyond its edge (a cam), wired to the bench's input; the function only where 0x2070 assigns
    it to that input and 0x2071/2 enables it; 0x2071/3 bit 2 says it is active low."""
    b = drive.bench
    i = b.screw_index(drive)
    if i is None or drive.get(0x2070, b.switch_input) != HOME_SWITCH_FUNCTION or \
            not drive.get(0x2071, 2) & HOME_SWITCH_BIT:
        return False
    pressed = b.q[i] >= b.home_switch[i] and not b.faults.home_switch_broken
    level = pressed != b.faults.home_switch_inverted           # a normally-closed switch reads inverted
    return level != bool(drive.get(0x2071, 3) & HOME_SWITCH_BIT)


def target(drive, q):
    """Homing Mode: home switch (methods 7/23 positive, 11/27 negative speed; the switch a cam
    over the stroke beyond its edge: found active at the start, the search runs the other way
    to its edge; the index pulse is not emulated), current threshold against the screw's end
    (-3 positive, -4 negative), or the actual position (35). Other methods end in a homing error."""
    b = drive.bench
    i = b.screw_index(drive)
    method = drive.get(0x6098)
    if drive.homing is None:
        return drive.demand
    if method == 35:
        referenced(drive, q)
        return q
    sign = {7: 1.0, 23: 1.0, -3: 1.0, 11: -1.0, 27: -1.0, -4: -1.0}.get(method)
    if sign is None:
        drive.homing, drive.homing_status = None, ds402.HOMING_ERROR
        return None
    switch = method in (7, 23, 11, 27)
    mark = b.home_switch[i] if switch else b.stops[i][1 if sign > 0 else 0]
    offset = b.encoder.to_metres(drive.get(0x607C))
    if drive.homing == "start":
        drive.start_active = switch and drive.home_switch_active()
        drive.homing_dir = -sign if drive.start_active else sign
        drive.homing = "search"
    if drive.homing == "search":
        if switch and drive.home_switch_active() != drive.start_active:     # the edge
            drive.homing, drive.demand_speed = "back", 0.0
            return mark
        if not switch and drive.demand * sign > mark * sign + 0.0005 and abs(q - mark) < 0.0005:
            drive.homing, drive.demand, drive.demand_speed = "back", q, 0.0   # current threshold reached
            return q
        return drive.demand + drive.homing_dir * 1.0        # on at the homing speed until something happens
    if drive.homing == "back":
        target = mark - sign * offset
        if abs(drive.demand - target) < 1e-6 and abs(q - target) < 2e-4:
            referenced(drive, q)
        return target
    return drive.demand

def referenced(drive, q):
    b = drive.bench
    drive.offset_counts = drive.get(0x2081) - drive.encoder_sign * b.encoder.to_counts(q)
    drive.referenced, drive.homing = True, None
    drive.homings += 1
    drive.homing_status = ds402.HOMING_ATTAINED | ds402.TARGET_REACHED
