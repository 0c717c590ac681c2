"""CiA 402 drive state machine, as the EPOS2 implements it: statusword decoding and the
controlword commands (Firmware Specification, 'Device Control'). Pure functions, shared by the
driver and the emulated drive."""

from __future__ import annotations

import enum

FAULT_BIT = 0x0008
FAULT_RESET = 0x0080


class State(enum.Enum):
    NOT_READY = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# (mask, value) of the statusword bits 0-3, 5, 6 per state (CiA 402 Table 30)
_PATTERNS = [
    (0x4F, 0x00, State.NOT_READY),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
]

STATUSWORD = {state: value for _, value, state in _PATTERNS}   # a statusword that decodes to each state

# Controlword commands (bits 0-3, 7)
SHUTDOWN = 0x0006
SWITCH_ON = 0x0007
ENABLE_OPERATION = 0x000F
DISABLE_VOLTAGE = 0x0000
QUICK_STOP = 0x0002
DISABLE_OPERATION = 0x0007
START_HOMING = 0x001F          # enable operation + bit 4 (homing operation start, mode 6)

# Statusword bits beyond the state (CiA 402; EPOS2 Firmware Specification 'Statusword')
TARGET_REACHED = 0x0400
HOMING_ATTAINED = 0x1000
HOMING_ERROR = 0x2000


def decode(statusword: int) -> State:
    for mask, value, state in _PATTERNS:
        if statusword & mask == value:
            return state
    return State.NOT_READY


def next_state(state: State, controlword: int, fault_edge: bool) -> State:
    """The drive side: the state after a controlword command, by the transitions of CiA 402's state
    machine (numbers in the comments); fault reset on a rising edge of bit 7. A command that has no
    transition from ``state`` leaves it unchanged (shutdown does not leave QUICK STOP ACTIVE)."""
    S = State
    if state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
        return S.SWITCH_ON_DISABLED if fault_edge else state                       # 15
    if state == S.NOT_READY:
        return state
    if controlword & 0x02 == 0:                                                    # disable voltage
        return S.SWITCH_ON_DISABLED                                                # 7, 9, 10, 12
    if controlword & 0x04 == 0:                                                    # quick stop
        return S.QUICK_STOP_ACTIVE if state == S.OPERATION_ENABLED else (          # 11
            state if state == S.QUICK_STOP_ACTIVE else S.SWITCH_ON_DISABLED)       # 7, 10
    cmd = controlword & 0x0F
    table = {
        (S.SWITCH_ON_DISABLED, 0x06): S.READY_TO_SWITCH_ON,                        # 2
        (S.READY_TO_SWITCH_ON, 0x07): S.SWITCHED_ON,                               # 3
        (S.READY_TO_SWITCH_ON, 0x0F): S.OPERATION_ENABLED,                         # 3 + 4 (EPOS2)
        (S.SWITCHED_ON, 0x0F): S.OPERATION_ENABLED,                                # 4
        (S.SWITCHED_ON, 0x06): S.READY_TO_SWITCH_ON,                               # 6
        (S.OPERATION_ENABLED, 0x07): S.SWITCHED_ON,                                # 5
        (S.OPERATION_ENABLED, 0x06): S.READY_TO_SWITCH_ON,                         # 8
        (S.QUICK_STOP_ACTIVE, 0x0F): S.OPERATION_ENABLED,                          # 16
    }
    return table.get((state, cmd), state)


# EPOS2 error codes (EMCY / 0x1003), Firmware Specification 'Error Code Definition' (subset);
# 0xFF06 is the negative limit switch (not 'sensor resolution').
ERROR_CODES = {
    0x0000: "no error", 0x1000: "generic error", 0x2310: "over current", 0x3210: "over voltage",
    0x3220: "under voltage", 0x4210: "over temperature", 0x5113: "supply voltage (+5 V) too low",
    0x5400: "power stage protection", 0x6100: "internal software", 0x6320: "software parameter",
    0x7320: "position sensor", 0x8110: "CAN overrun (objects lost)", 0x8111: "CAN overrun",
    0x8120: "CAN passive mode", 0x8130: "CAN life guard / heartbeat", 0x8150: "CAN transmit COB-ID collision",
    0x81FD: "CAN bus off", 0x81FE: "CAN Rx queue overrun", 0x81FF: "CAN Tx queue overrun",
    0x8210: "PDO not processed due to length error", 0x8220: "PDO length exceeded",
    0x8611: "following error", 0xFF01: "hall sensor", 0xFF02: "index processing", 0xFF03: "encoder resolution",
    0xFF04: "hall sensor not found", 0xFF06: "negative limit switch", 0xFF07: "positive limit switch",
    0xFF08: "hall angle detection", 0xFF09: "software position limit", 0xFF0A: "position sensor breach",
    0xFF0B: "system overloaded",
}


def describe_error(code: int) -> str:
    return ERROR_CODES.get(code, f"unknown error 0x{code:04X}")
