"""What the emulated EPOS2's SDO server refuses, as a real drive does. Values outside the EDS limits;
PDO parameters outside pre-operational; a mapping changed while its PDO is valid or its count is
not 0, objects that cannot be mapped, more than 64 bits; a COB-ID changed while valid, a TPDO
COB-ID without bit 30; transmission types other than 1, 253 (TPDOs) and 255; modes and homing
methods the EPOS2 does not have; motor and sensor data while the power stage is on.
"""

from __future__ import annotations

from canopen.sdo.exceptions import SdoAbortedError

from ..hardware import ds402
from ..hardware.pdo import COB_INVALID, COB_NO_RTR

ABORT_RANGE = 0x06090030          # value range of parameter exceeded
ABORT_STATE = 0x08000022          # data cannot be transferred because of the present device state
ABORT_NOT_MAPPABLE = 0x06040041   # object cannot be mapped to the PDO
ABORT_PDO_LENGTH = 0x06040042     # the number and length of the objects would exceed the PDO length
EPOS2_MODES = {1, 3, 6, 7, -1, -2, -3, -5, -6}
EPOS2_HOMING_METHODS = {-4, -3, -2, -1, 1, 2, 7, 8, 11, 12, 17, 18, 23, 24, 27, 28, 33, 34, 35}
MOTOR_DATA = (0x6402, 0x6410, 0x2210)
POWERED = (ds402.State.SWITCHED_ON, ds402.State.OPERATION_ENABLED, ds402.State.QUICK_STOP_ACTIVE)


def refuse(drive, index, subindex, value, od):
    """Raise the abort code a real EPOS2 answers this SDO download with (see the module doc)."""
    if isinstance(value, int) and ((od.min is not None and value < od.min) or (od.max is not None and value > od.max)):
        raise SdoAbortedError(ABORT_RANGE)
    comm = 0x1400 <= index <= 0x1403 or 0x1800 <= index <= 0x1803
    mapping = 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03
    if (comm or mapping) and drive.operational:
        raise SdoAbortedError(ABORT_STATE)
    if comm:
        current = drive.get(index, 1)
        if subindex == 1 and not current & COB_INVALID and not value & COB_INVALID \
                and value & 0x7FF != current & 0x7FF:
            raise SdoAbortedError(ABORT_RANGE)       # a valid PDO's COB-ID does not change
        if subindex == 1 and index >= 0x1800 and not value & COB_NO_RTR:
            raise SdoAbortedError(ABORT_RANGE)       # the EPOS2's TPDOs do not answer remote frames
        if subindex == 2 and value not in ({1, 253, 255} if index >= 0x1800 else {1, 255}):
            raise SdoAbortedError(ABORT_RANGE)
        if subindex == 3 and not current & COB_INVALID:
            raise SdoAbortedError(ABORT_STATE)
    if mapping:
        if not drive.get(index - 0x200, 1) & COB_INVALID:
            raise SdoAbortedError(ABORT_STATE)
        entries = [value] if subindex else [drive.get(index, k) for k in range(1, value + 1)]
        if subindex and drive.get(index, 0) != 0:
            raise SdoAbortedError(ABORT_STATE)
        for entry in entries:
            try:
                target = drive._var(entry >> 16, (entry >> 8) & 0xFF)
            except KeyError:
                raise SdoAbortedError(ABORT_NOT_MAPPABLE) from None
            if not target.pdo_mappable or len(target) != entry & 0xFF:
                raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        if not subindex and sum(e & 0xFF for e in entries) > 64:
            raise SdoAbortedError(ABORT_PDO_LENGTH)
    if index == 0x6060 and value not in EPOS2_MODES or index == 0x6098 and value not in EPOS2_HOMING_METHODS:
        raise SdoAbortedError(ABORT_RANGE)
    if index in MOTOR_DATA and drive.state in POWERED:
        raise SdoAbortedError(ABORT_STATE)
