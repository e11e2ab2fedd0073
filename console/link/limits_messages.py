"""The board's pulse limits messages (``firmware/PROTOCOL.md``, "Pulse limits"): LIMITS_REQ, LIMITS_SET and the
LIMITS reply. Pure: stdlib only; ``console.link.protocol`` registers them with the frame codec and re-exports them.

A window is ``(min_us, max_us)`` per channel 0..5. The board keeps the windows in force in its data EEPROM; a
host may only narrow its compiled bounds (``LimitsTable.COMPILED``), never widen them.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

from console.link.protocol_base import CHANNELS, MsgType, u16_field, unpack_exact

class LimitsTable(IntEnum):
    """Which table LIMITS_REQ asks for."""

    IN_FORCE = 0  # what every pulse is clamped to now (from the EEPROM, or the compiled bounds)
    COMPILED = 1  # the compiled absolute bounds: LIMITS_SET may narrow them, never widen them


class LimitsOrigin(IntEnum):
    """Where the limits in force came from (a LIMITS reply's origin byte)."""

    COMPILED = 0
    EEPROM = 1


LIMITS_PAYLOAD_SIZE = 26  # u8 table, u8 origin, 6 x (u16 min, u16 max)


def _windows(values: Sequence[Sequence[int]], what: str) -> tuple[tuple[int, int], ...]:
    values = tuple(values)
    if len(values) != CHANNELS:
        raise ValueError(f"{what} needs {CHANNELS} (min, max) pairs, got {len(values)}")
    out = []
    for ch, pair in enumerate(values):
        low, high = tuple(pair)
        out.append((u16_field(low, f"{what}[{ch}] min"), u16_field(high, f"{what}[{ch}] max")))
    return tuple(out)


def _pack_windows(windows: tuple[tuple[int, int], ...]) -> bytes:
    return struct.pack("<12H", *(v for pair in windows for v in pair))


def _unpack_windows(data: bytes) -> tuple[tuple[int, int], ...]:
    v = unpack_exact("<12H", data)
    return tuple((v[2 * ch], v[2 * ch + 1]) for ch in range(CHANNELS))


@dataclass(frozen=True)
class LimitsRequest:
    """Ask the board for a table of per-channel pulse windows; it answers LIMITS."""

    table: int = LimitsTable.IN_FORCE
    TYPE: ClassVar[MsgType] = MsgType.LIMITS_REQ

    def __post_init__(self) -> None:
        if self.table not in tuple(LimitsTable):
            raise ValueError(f"table must be 0 (in force) or 1 (compiled), got {self.table!r}")

    def payload(self) -> bytes:
        return bytes([int(self.table)])

    @classmethod
    def from_payload(cls, payload: bytes) -> LimitsRequest:
        (table,) = unpack_exact("<B", payload)
        return cls(table)


@dataclass(frozen=True)
class LimitsSet:
    """Store per-channel (min, max) pulse windows in the board's EEPROM and put them in force.

    The board ACKs only once they are written and read back; it NAKs ``LIMITS`` for a window wider than its
    compiled bounds or with min >= max, ``POSITION`` when a servo that is on sits or is going outside its new
    window, ``EEPROM`` when the EEPROM did not keep them. A NAK changes nothing.
    """

    windows: tuple[tuple[int, int], ...]
    TYPE: ClassVar[MsgType] = MsgType.LIMITS_SET

    def __post_init__(self) -> None:
        object.__setattr__(self, "windows", _windows(self.windows, "windows"))

    def payload(self) -> bytes:
        return _pack_windows(self.windows)

    @classmethod
    def from_payload(cls, payload: bytes) -> LimitsSet:
        return cls(_unpack_windows(payload))


@dataclass(frozen=True)
class Limits:
    """The board's answer to LIMITS_REQ: one table of (min, max) pulse windows, and where it came from."""

    table: int
    origin: int
    windows: tuple[tuple[int, int], ...]
    TYPE: ClassVar[MsgType] = MsgType.LIMITS

    def __post_init__(self) -> None:
        for name in ("table", "origin"):
            if not 0 <= getattr(self, name) <= 0xFF:
                raise ValueError(f"{name} must be a byte, got {getattr(self, name)!r}")
        object.__setattr__(self, "windows", _windows(self.windows, "windows"))

    @property
    def from_eeprom(self) -> bool:
        return self.origin == LimitsOrigin.EEPROM

    def payload(self) -> bytes:
        return bytes([self.table, self.origin]) + _pack_windows(self.windows)

    @classmethod
    def from_payload(cls, payload: bytes) -> Limits:
        if len(payload) != LIMITS_PAYLOAD_SIZE:
            raise ValueError(f"payload must be {LIMITS_PAYLOAD_SIZE} bytes, got {len(payload)}")
        return cls(payload[0], payload[1], _unpack_windows(payload[2:]))

    def to_json(self) -> dict:
        return {"table": LimitsTable(self.table).name.lower() if self.table in tuple(LimitsTable) else self.table,
                "origin": "eeprom" if self.from_eeprom else "compiled",
                "windows": [list(pair) for pair in self.windows]}
