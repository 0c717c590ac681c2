"""The PDO layout the driver configures on each EPOS2 and the emulated drive decodes.

RPDO1 (0x200 + id): controlword 0x6040 (16 bit) + set-point (32 bit): 0x2062 in Position Mode,
0x206B in Velocity Mode. TPDO1 (0x180 + id): statusword 0x6041 + position actual 0x6064.
TPDO2 (0x280 + id): velocity actual 0x606C + analog inputs 0x207C/1 and /2 (mV). All
synchronous (transmission type 1: taken over / sent at each SYNC).
"""

from __future__ import annotations

import struct

POSITION_MODE = -1   # EPOS2 Position Mode (0x6060); canopen's BaseNode402 cannot name it
VELOCITY_MODE = -2

SETPOINT = {POSITION_MODE: 0x2062, VELOCITY_MODE: 0x206B}


def mapping_entry(index: int, sub: int, bits: int) -> int:
    return (index << 16) | (sub << 8) | bits


def rpdo1_mapping(mode: int):
    return [mapping_entry(0x6040, 0, 16), mapping_entry(SETPOINT[mode], 0, 32)]


TPDO1_MAPPING = [mapping_entry(0x6041, 0, 16), mapping_entry(0x6064, 0, 32)]
TPDO2_MAPPING = [mapping_entry(0x606C, 0, 32), mapping_entry(0x207C, 1, 16), mapping_entry(0x207C, 2, 16)]

RPDO1 = struct.Struct("<Hi")
TPDO1 = struct.Struct("<Hi")
TPDO2 = struct.Struct("<ihh")


def cob_ids(node_id: int) -> dict:
    return {"rpdo1": 0x200 + node_id, "tpdo1": 0x180 + node_id, "tpdo2": 0x280 + node_id,
            "emcy": 0x80 + node_id, "heartbeat": 0x700 + node_id, "sdo_rx": 0x600 + node_id}
