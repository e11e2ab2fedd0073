"""The tests' own CRC-16/CCITT-FALSE, bit by bit as the firmware computes it.

It is deliberately independent of console/link/protocol.py (which uses ``binascii.crc_hqx``): the product's
CRC and this one check each other, and the firmware tests frame bytes with this one alone.
"""

from __future__ import annotations


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc
