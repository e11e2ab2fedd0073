"""The vocabulary of the binary protocol (``firmware/PROTOCOL.md``): frame sizes, TYPE bytes, NAK reasons,
STATUS flags, the CRC, and the field checks every message uses.

Split out of ``console.link.protocol`` (which re-exports all of it) so that message families living in their
own modules, like ``console.link.limits_messages``, can share it without importing the codec. Pure: stdlib only.
"""

from __future__ import annotations

import binascii
import struct
from enum import IntEnum

SYNC = 0xA5
MAX_PAYLOAD = 48
HEADER_SIZE = 4  # SYNC LEN SEQ TYPE
CRC_SIZE = 2
OVERHEAD = HEADER_SIZE + CRC_SIZE
CHANNELS = 6


class MsgType(IntEnum):
    """Frame TYPE byte. Host -> board types are below 0x80, board -> host replies at or above it."""

    SET_TARGETS = 0x01
    STOP = 0x02
    LIMP = 0x03
    STATUS_REQ = 0x04
    HEARTBEAT = 0x05
    WATCHDOG_CFG = 0x06
    SLEW_CFG = 0x07
    LIMITS_REQ = 0x08
    LIMITS_SET = 0x09
    ACK = 0x80
    NAK = 0x81
    STATUS = 0x82
    LIMITS = 0x83


class NakReason(IntEnum):
    """Why the board refused a frame (the one payload byte of a NAK)."""

    CRC = 1
    LENGTH = 2
    TYPE = 3
    PAYLOAD = 4
    TIMEOUT = 5
    STALE = 6  # a SET_TARGETS older than the newest one applied: not applied (the sequence rule)
    LIMITS = 7  # LIMITS_SET: a window wider than the compiled bounds, or min >= max
    POSITION = 8  # LIMITS_SET: a servo that is on sits or goes outside the new window (move it first)
    EEPROM = 9  # LIMITS_SET: the EEPROM did not keep what was written; the old limits stay in force


# NAKs that refuse what a frame asked for (the board is fine, the request was not): reported to the caller.
REFUSAL_REASONS = frozenset({NakReason.LIMITS, NakReason.POSITION, NakReason.EEPROM})


class StatusFlag(IntEnum):
    """Bits of the STATUS flags byte."""

    MOVING = 0x01
    STARTED = 0x02
    WATCHDOG_ENABLED = 0x04
    WATCHDOG_TRIPPED = 0x08
    LIMP = 0x10


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE. ``binascii.crc_hqx`` is exactly this CRC (polynomial 0x1021, MSB first, no final
    XOR) once seeded with 0xFFFF, in C: no reason to keep a Python loop over bits on every frame."""
    return binascii.crc_hqx(data, crc)


def u16_field(value: int, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 0xFFFF:
        raise ValueError(f"{what} must be an integer 0..65535, got {value!r}")
    return value


def pulses_field(values: tuple[int, ...] | list[int], what: str) -> tuple[int, ...]:
    values = tuple(values)
    if len(values) != CHANNELS:
        raise ValueError(f"{what} needs {CHANNELS} values (one per channel), got {len(values)}")
    return tuple(u16_field(v, f"{what}[{i}]") for i, v in enumerate(values))


def unpack_exact(fmt: str, payload: bytes) -> tuple:
    """``struct.unpack`` that raises ValueError (a payload error to the decoder) on a payload of the wrong size."""
    size = struct.calcsize(fmt)
    if len(payload) != size:
        raise ValueError(f"payload must be {size} bytes, got {len(payload)}")
    return struct.unpack(fmt, payload)
