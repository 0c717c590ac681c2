"""Write ``hardware/epos2_70_10.eds``, the project's own description of the 59 EPOS2 70/10 objects
the driver and the emulator use, from the values of the maker's EDS (types, access, defaults: the
four RxPDOs valid on 0x200/0x300/0x400/0x500 + id, TxPDO1 valid, ...) as canopen reads them, written
out by canopen's EDS exporter with our own file information. Not a copy of the maker's file.

    python scripts/subset_eds.py ../shared/reference/epos2_70_10_vendor.eds
"""

import io
import sys
from pathlib import Path

import canopen
from canopen.objectdictionary import ObjectDictionary, eds

INDICES = [0x1000, 0x1001, 0x1003, 0x1005, 0x100C, 0x100D, 0x1014, 0x1016, 0x1017, 0x1018,
           *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804), *range(0x1A00, 0x1A04),
           0x2062, 0x206B, 0x2070, 0x2071, 0x207C, 0x2080, 0x2081, 0x2210, 0x6007, 0x6040, 0x6041, 0x6060, 0x6061, 0x6062,
           0x6064, 0x6065, 0x606C, 0x607C, 0x607D, 0x607F, 0x6083, 0x6084, 0x6085, 0x6098, 0x6099, 0x609A,
           0x60C5, 0x60F6, 0x60F9, 0x60FB, 0x60FF, 0x6402, 0x6410]
HEADER = """; ropeclean-drake's object dictionary for the maxon EPOS2 70/10: the objects the driver
; (ropeclean_drake/hardware/epos2.py) and the emulated bench use, with the types, access and defaults
; of the maker's EDS, written by scripts/subset_eds.py. tests/test_hardware_station.py checks every entry
; against the maker's EDS when it is available. Point bench.yaml's drives.object_dictionary at the
; maker's EDS to use that instead.
"""


def main(vendor: str, out: str = "hardware/epos2_70_10.eds"):
    source = canopen.import_od(vendor)
    od = ObjectDictionary()
    for index in INDICES:
        od.add_object(source[index])
    od.device_information = source.device_information
    od.comments = "ropeclean-drake subset"
    buffer = io.StringIO()
    eds.export_eds(od, buffer, file_info={"FileName": "epos2_70_10.eds", "FileVersion": "2",
                                          "Description": "EPOS2 70/10 objects used by ropeclean-drake",
                                          "CreatedBy": "ropeclean-drake scripts/subset_eds.py"})
    Path(out).write_text(HEADER + buffer.getvalue())
    print(f"{out}: {len(INDICES)} objects")


if __name__ == "__main__":
    main(*sys.argv[1:])
