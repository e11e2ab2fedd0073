#!/usr/bin/env python3
"""Flash and RAM use of the PIC18F452 firmware; fails above 75 % of either.

usage: size.py firmware.hex firmware.map
Flash: bytes the Intel HEX file programs below 0x8000 (32 KiB program memory;
config words at 0x300000 excluded).  RAM: gplink map udata sections below
0x600 (1536 bytes of GPR; the SFRs at 0xF80+ excluded), software stack included.
Python 3 stdlib only.
"""
import re
import sys

FLASH, RAM, LIMIT = 32768, 1536, 0.75


def flash_used(path):
    used, upper = 0, 0
    for line in open(path):
        line = line.strip()
        if not line.startswith(":"):
            continue
        n, addr, typ = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        if typ == 4:
            upper = int(line[9:13], 16) << 16
        elif typ == 0 and upper + addr < FLASH:
            used += n
    return used


def ram_used(path):
    used, stack = 0, 0
    pat = re.compile(r"^\s*(\S+)\s+udata\s+0x([0-9a-fA-F]+)\s+data\s+0x([0-9a-fA-F]+)")
    for line in open(path):
        m = pat.match(line)
        if m and int(m.group(2), 16) < RAM:
            size = int(m.group(3), 16)
            used += size
            if "stack" in m.group(1):
                stack += size
    return used, stack


def main():
    hexf, mapf = sys.argv[1], sys.argv[2]
    f = flash_used(hexf)
    r, st = ram_used(mapf)
    ok = f <= LIMIT * FLASH and r <= LIMIT * RAM
    print("size: flash %5d / %d bytes (%4.1f %%)   RAM %4d / %d bytes (%4.1f %%, incl. %d stack)   limit 75 %%: %s"
          % (f, FLASH, 100.0 * f / FLASH, r, RAM, 100.0 * r / RAM, st, "ok" if ok else "EXCEEDED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
