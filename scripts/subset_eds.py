"""Write ``hardware/epos2_70_10.eds``: the objects ropeclean-drake uses, copied section by section
from the maker's EDS (defaults included: the four RxPDOs valid on 0x200/0x300/0x400/0x500 + id,
TxPDO1 valid, ...), so that a fresh clone's emulated drive starts as a real EPOS2 does.

    python scripts/subset_eds.py ../shared/reference/epos2_70_10_vendor.eds
"""

import re
import sys
from pathlib import Path

INDICES = [0x1000, 0x1001, 0x1003, 0x1005, 0x100C, 0x100D, 0x1014, 0x1016, 0x1017, 0x1018,
           *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804), *range(0x1A00, 0x1A04),
           0x2062, 0x206B, 0x207C, 0x2080, 0x2081, 0x2210, 0x6007, 0x6040, 0x6041, 0x6060, 0x6061, 0x6062,
           0x6064, 0x6065, 0x606C, 0x607C, 0x607D, 0x607F, 0x6083, 0x6084, 0x6085, 0x6098, 0x6099, 0x609A,
           0x60C5, 0x60FF, 0x6410]
HEADER = """; ropeclean-drake's object dictionary for the maxon EPOS2 70/10: the objects the driver
; (ropeclean_drake/hardware/epos2.py) and the emulated bench use, copied with their defaults from the
; maker's EDS by scripts/subset_eds.py. tests/test_hardware.py checks every entry against the maker's
; EDS when it is available. Point bench.yaml's drives.object_dictionary at the maker's EDS to use it.
"""


def main(vendor: str, out: str = "hardware/epos2_70_10.eds"):
    text = Path(vendor).read_text(encoding="latin-1")
    sections = {}
    for block in re.split(r"\n(?=\[)", text):
        m = re.match(r"\[([^\]]+)\]", block.strip())
        if m:
            sections[m.group(1).upper()] = block.strip()
    keep = [f"{i:04X}" for i in INDICES]
    body = [HEADER, sections["FILEINFO"], sections["DEVICEINFO"], sections["DUMMYUSAGE"]]
    mandatory = [k for k in keep if int(k, 16) in (0x1000, 0x1001, 0x1018)]
    optional = [k for k in keep if k not in mandatory and int(k, 16) < 0x2000 or int(k, 16) >= 0x6000]
    manufacturer = [k for k in keep if 0x2000 <= int(k, 16) < 0x6000]
    for name, group in (("MandatoryObjects", mandatory), ("OptionalObjects", optional),
                        ("ManufacturerObjects", manufacturer)):
        body.append(f"[{name}]\nSupportedObjects={len(group)}\n" +
                    "\n".join(f"{n}=0x{k}" for n, k in enumerate(group, start=1)))
    for k in keep:
        if k not in sections:
            raise SystemExit(f"0x{k} is not in {vendor}")
        body.append(sections[k])
        body += [sections[s] for s in sections if re.fullmatch(f"{k}SUB[0-9A-F]+", s)]
    Path(out).write_text("\n\n".join(body) + "\n")
    print(f"{out}: {len(keep)} objects")


if __name__ == "__main__":
    main(*sys.argv[1:])
