"""The PDO layout, declared once: what the driver writes into each EPOS2, what the station packs
and unpacks, and what the bus-load budget counts. The emulated drive does *not* use it: it decodes
frames by the mapping the master actually wrote into its object dictionary, as a drive does.

Slimmed map (CiA 301 PDO numbering; every other RPDO and TPDO of the drive is invalidated):

=========  ======  =============================================================  ============
drive      PDO     mapped objects                                                 transmission
=========  ======  =============================================================  ============
screw      RPDO1   controlword 0x6040 (16), position set-point 0x2062 (32)          1: at SYNC
screw      TPDO1   statusword 0x6041 (16), position 0x6064 (32), analog 0x207C/1    1: each SYNC
brush      RPDO1   controlword 0x6040 (16), target velocity 0x60FF (32)             255: at once
brush      TPDO1   statusword 0x6041 (16), velocity actual 0x606C (32)              255: on change,
                                                                                  inhibit 10 ms
=========  ======  =============================================================  ============

Only transmission types 1 and 255 are used (the EPOS2 lists 1, 253 and 255; 253 answers a remote
request, which the TPDOs' bit 30 refuses). Bit 30 of a TPDO's COB-ID stays set in every write.

Order on the bus: each cycle sends SYNC first, then the set-points. A synchronous RPDO takes effect
at the next SYNC, so a set-point acts one period after the SYNC it follows, always: sent before
SYNC, it would act at that SYNC or one later depending on whether the adapter's mailboxes let SYNC
(0x080, the higher priority) overtake it.

The screws' velocity is the difference of consecutive positions (0x606C no longer fits in the
screws' one TPDO); the brush runs in Profile Velocity Mode, so it ramps, and its set-point is
sent only when it changes (and at 1/``BRUSH_EVERY_S``, so that a lost frame heals).
"""

from __future__ import annotations

import dataclasses

POSITION_MODE = -1          # EPOS2 Position Mode (0x6060); canopen's BaseNode402 cannot name it
PROFILE_VELOCITY_MODE = 3   # CiA 402 Profile Velocity Mode (ramps with 0x6083 / 0x6084)
HOMING_MODE = 6

RPDO_BASE = (0x200, 0x300, 0x400, 0x500)     # CiA 301 pre-defined connection set
TPDO_BASE = (0x180, 0x280, 0x380, 0x480)
COB_INVALID = 0x80000000                     # bit 31: PDO not valid
COB_NO_RTR = 0x40000000                      # bit 30 (TPDO): no remote request allowed
SYNCHRONOUS, ASYNCHRONOUS = 1, 255
BRUSH_EVERY_S = 0.01                         # s between brush TPDOs and repeated brush RPDOs


@dataclasses.dataclass(frozen=True)
class Field:
    name: str
    index: int
    sub: int
    bits: int
    signed: bool

    @property
    def entry(self) -> int:
        """The mapping entry of 0x1600 / 0x1A00: index << 16 | sub << 8 | length in bits."""
        return (self.index << 16) | (self.sub << 8) | self.bits


CONTROLWORD = Field("controlword", 0x6040, 0, 16, False)
STATUSWORD = Field("statusword", 0x6041, 0, 16, False)
POSITION_SETPOINT = Field("setpoint", 0x2062, 0, 32, True)
TARGET_VELOCITY = Field("setpoint", 0x60FF, 0, 32, True)
POSITION_ACTUAL = Field("position", 0x6064, 0, 32, True)
VELOCITY_ACTUAL = Field("velocity", 0x606C, 0, 32, True)
ANALOG_1 = Field("analog", 0x207C, 1, 16, True)


@dataclasses.dataclass(frozen=True)
class Pdo:
    direction: str            # "rpdo" (master -> drive) or "tpdo"
    number: int               # 1..4
    fields: tuple
    transmission: int = SYNCHRONOUS
    inhibit_100us: int | None = None   # sub 3 of the communication parameter: least time between two TPDOs

    @property
    def comm_index(self) -> int:
        return (0x1400 if self.direction == "rpdo" else 0x1800) + self.number - 1

    @property
    def map_index(self) -> int:
        return (0x1600 if self.direction == "rpdo" else 0x1A00) + self.number - 1

    def cob_id(self, node_id: int) -> int:
        return (RPDO_BASE if self.direction == "rpdo" else TPDO_BASE)[self.number - 1] + node_id

    def cob_entry(self, node_id: int) -> int:
        """Value of 0x14xx/0x18xx sub 1 for a valid PDO (TPDOs keep the drive's no-RTR bit 30)."""
        return self.cob_id(node_id) | (COB_NO_RTR if self.direction == "tpdo" else 0)

    @property
    def size(self) -> int:
        return sum(f.bits for f in self.fields) // 8

    def pack(self, **values) -> bytes:
        return b"".join(int(values[f.name]).to_bytes(f.bits // 8, "little", signed=f.signed) for f in self.fields)

    def unpack(self, data: bytes) -> dict | None:
        """The fields of a frame, or None if it is shorter than the mapping."""
        if len(data) < self.size:
            return None
        out, at = {}, 0
        for f in self.fields:
            n = f.bits // 8
            out[f.name] = int.from_bytes(bytes(data[at:at + n]), "little", signed=f.signed)
            at += n
        return out


@dataclasses.dataclass(frozen=True)
class DriveLayout:
    """The PDOs of one drive role; every PDO not listed here is invalidated at bring-up."""
    mode: int
    rpdo: Pdo
    tpdo: Pdo


def screw_layout() -> DriveLayout:
    return DriveLayout(POSITION_MODE, Pdo("rpdo", 1, (CONTROLWORD, POSITION_SETPOINT), SYNCHRONOUS),
                       Pdo("tpdo", 1, (STATUSWORD, POSITION_ACTUAL, ANALOG_1), SYNCHRONOUS))


def brush_layout(period: float) -> DriveLayout:
    return DriveLayout(PROFILE_VELOCITY_MODE, Pdo("rpdo", 1, (CONTROLWORD, TARGET_VELOCITY), ASYNCHRONOUS),
                       Pdo("tpdo", 1, (STATUSWORD, VELOCITY_ACTUAL), ASYNCHRONOUS,
                           inhibit_100us=int(round(BRUSH_EVERY_S / 100e-6))))


def brush_every(period: float) -> int:
    """SYNCs between the brush's repeated set-points, and at most between its TPDOs (their inhibit time)."""
    return max(1, min(240, round(BRUSH_EVERY_S / period)))


# --- bus load ------------------------------------------------------------------------------------
def frame_bits(data_bytes: int, worst_case: bool = False) -> int:
    """Bits a standard (11-bit) data frame occupies on the bus, with the 3-bit intermission:
    47 + 8 n nominal; worst-case bit stuffing adds floor((34 + 8 n - 1) / 4) (Davis et al. 2007)."""
    bits = 47 + 8 * data_bytes
    return bits + ((34 + 8 * data_bytes - 1) // 4 if worst_case else 0)


def bus_budget(period: float, bitrate: int, n_screws: int = 2, ir_every: int = 1, load_cells_on_node: bool = False,
               heartbeats_per_s: float = 0.0, layouts=None) -> dict:
    """Bits per control period the cyclic traffic needs, against what the bus carries in a period.

    Counts SYNC, the RPDOs and TPDOs of ``layouts`` (default: the slimmed map), the sensor node's
    frames and the heartbeats, each PDO at its transmission rate."""
    screw = screw_layout()
    brush = brush_layout(period)
    layouts = layouts or [screw] * n_screws + [brush]
    frames = [("SYNC", 0, 1.0)]
    for k, layout in enumerate(layouts):
        for pdo in (layout.rpdo, layout.tpdo):
            rate = 1.0 / (brush_every(period) if pdo.transmission == ASYNCHRONOUS else pdo.transmission)
            frames.append((f"drive {k + 1} {pdo.direction}{pdo.number}", pdo.size, rate))
    frames.append(("IR sensors", 8, 1.0 / ir_every))
    if load_cells_on_node:
        frames.append(("load cells", 4, 1.0))
    frames.append(("heartbeats", 1, heartbeats_per_s * period))
    nominal = sum(frame_bits(n) * rate for _, n, rate in frames)
    worst = sum(frame_bits(n, True) * rate for _, n, rate in frames)
    capacity = bitrate * period
    return {"period": period, "bitrate": bitrate, "frames": frames, "bits": nominal, "bits_worst": worst,
            "capacity": capacity, "load": nominal / capacity, "load_worst": worst / capacity,
            "tpdo_burst_s": sum(frame_bits(layout.tpdo.size, True) for layout in layouts) / bitrate}


def describe_budget(b: dict) -> str:
    return (f"bus load at {1 / b['period']:g} Hz, {b['bitrate'] / 1e6:g} Mbit/s: {b['bits']:.0f} bits a cycle "
            f"({b['bits_worst']:.0f} with worst-case stuffing) of {b['capacity']:.0f}: "
            f"{100 * b['load']:.0f} % ({100 * b['load_worst']:.0f} % worst case)")


def legacy_budget_bits(worst_case: bool = False) -> int:
    """Bits a cycle of the map before the slimming: SYNC, 3 RPDO1 (6 bytes), 3 TPDO1 (6) and
    3 TPDO2 (8) every SYNC, and the IR frame (8)."""
    return (frame_bits(0, worst_case) + 6 * frame_bits(6, worst_case) + 3 * frame_bits(8, worst_case)
            + frame_bits(8, worst_case))
