"""The binary framed protocol of ``firmware/PROTOCOL.md``: messages, frames, CRC, incremental decoder.

A frame on the wire is ``0xA5 LEN SEQ TYPE PAYLOAD[LEN] CRC_LO CRC_HI``. The CRC is CRC-16/CCITT-FALSE
(polynomial 0x1021, initial value 0xFFFF, no reflection) over ``LEN SEQ TYPE PAYLOAD``, sent little-endian.
The sync byte 0xA5 is above 0x7F, so it never occurs in the SSC-32 ASCII text that shares the port.

This module is part of the pure core: no pyserial, no asyncio. ``FrameDecoder`` accepts any chunking of the
byte stream (a frame may arrive one byte at a time or glued to the next one) and never raises on input: a
corrupt frame is counted and dropped, never delivered, and decoding resumes at the next sync byte, so one bad
length byte cannot swallow the good frames that follow.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Union

# The vocabulary and the limits messages live in their own modules; everything is re-exported here, so
# ``protocol.X`` stays the one name the rest of the console uses.
from console.link.limits_messages import (  # noqa: F401
    LIMITS_PAYLOAD_SIZE,
    Limits,
    LimitsOrigin,
    LimitsRequest,
    LimitsSet,
    LimitsTable,
)
from console.link.protocol_base import (  # noqa: F401
    CHANNELS,
    CRC_SIZE,
    HEADER_SIZE,
    MAX_PAYLOAD,
    OVERHEAD,
    REFUSAL_REASONS,
    SYNC,
    MsgType,
    NakReason,
    StatusFlag,
    crc16_ccitt,
)
from console.link.protocol_base import pulses_field as _pulses
from console.link.protocol_base import u16_field as _u16
from console.link.protocol_base import unpack_exact as _unpack

# --- messages ---------------------------------------------------------------------------------------
# Each message knows its TYPE, how to pack its payload and how to unpack one; ``from_payload`` raises
# ValueError on a payload of the wrong size, which the decoder counts as a payload error.


@dataclass(frozen=True)
class SetTargets:
    """Move every channel to its pulse (us) in ``move_ms``; a pulse of 0 turns that channel's output off."""

    pulses: tuple[int, ...]
    move_ms: int = 0
    TYPE: ClassVar[MsgType] = MsgType.SET_TARGETS

    def __post_init__(self) -> None:
        object.__setattr__(self, "pulses", _pulses(self.pulses, "pulses"))
        _u16(self.move_ms, "move_ms")

    def payload(self) -> bytes:
        return struct.pack("<7H", *self.pulses, self.move_ms)

    @classmethod
    def from_payload(cls, payload: bytes) -> SetTargets:
        *pulses, move_ms = _unpack("<7H", payload)
        return cls(tuple(pulses), move_ms)


@dataclass(frozen=True)
class _Empty:
    """A message whose meaning is its TYPE alone."""

    def payload(self) -> bytes:
        return b""

    @classmethod
    def from_payload(cls, payload: bytes):  # type: ignore[no-untyped-def]
        if payload:
            raise ValueError(f"{cls.__name__} has no payload, got {len(payload)} bytes")
        return cls()


@dataclass(frozen=True)
class Stop(_Empty):
    """Hold every servo where it is now (the outputs stay on)."""

    TYPE: ClassVar[MsgType] = MsgType.STOP


@dataclass(frozen=True)
class Limp(_Empty):
    """Turn every servo output off."""

    TYPE: ClassVar[MsgType] = MsgType.LIMP


@dataclass(frozen=True)
class StatusRequest(_Empty):
    TYPE: ClassVar[MsgType] = MsgType.STATUS_REQ


@dataclass(frozen=True)
class Heartbeat(_Empty):
    """Feeds the board's watchdog when there is nothing else to say."""

    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT


@dataclass(frozen=True)
class WatchdogConfig:
    """Arm the board's watchdog: no valid frame for ``timeout_ms`` and it stops. 0 disables it."""

    timeout_ms: int
    TYPE: ClassVar[MsgType] = MsgType.WATCHDOG_CFG

    def __post_init__(self) -> None:
        _u16(self.timeout_ms, "timeout_ms")

    def payload(self) -> bytes:
        return struct.pack("<H", self.timeout_ms)

    @classmethod
    def from_payload(cls, payload: bytes) -> WatchdogConfig:
        (timeout_ms,) = _unpack("<H", payload)
        return cls(timeout_ms)


@dataclass(frozen=True)
class SlewConfig:
    """The most each channel's pulse may change per 20 ms servo frame (us per frame, 0 = no limit).

    The firmware stretches any move that would be faster, whatever ``move_ms`` said, so no backlog of frames
    can move a servo faster than this. It keeps the values in RAM until the next SLEW_CFG or a reset (0 at
    boot): send it at every connect, with values from ``slew_us_per_frame``.
    """

    us_per_frame: tuple[int, ...]
    TYPE: ClassVar[MsgType] = MsgType.SLEW_CFG

    def __post_init__(self) -> None:
        object.__setattr__(self, "us_per_frame", _pulses(self.us_per_frame, "us_per_frame"))

    def payload(self) -> bytes:
        return struct.pack("<6H", *self.us_per_frame)

    @classmethod
    def from_payload(cls, payload: bytes) -> SlewConfig:
        return cls(_unpack("<6H", payload))


def slew_us_per_frame(
    us_per_deg: Sequence[float],
    max_deg_s: Sequence[float | None],
    frame_s: float = 0.02,
    margin: float = 1.25,
) -> tuple[int, ...]:
    """The six SLEW_CFG values for per-channel calibrations (us/deg) and joint speed limits (deg/s).

    Each value is ``ceil(|us_per_deg| * max_deg_s * frame_s * margin)`` us per frame, at least 1 and at most
    65535. Give the configured joint limits, not the speed-scaled ones: this is the arm's ceiling, the
    firmware's own line of defence, not the pace of one motion. The margin (25 % by default) keeps planned
    motion, which is already within the limits, from ever being stretched by pulse rounding or a frame that
    the host writes a little late; only a burst that would replay motion faster than the arm may move (a
    stalled link flushing its backlog) is slowed. A limit of ``None`` or infinity gives 0: no limit.
    """
    if len(us_per_deg) != CHANNELS or len(max_deg_s) != CHANNELS:
        raise ValueError(f"need {CHANNELS} calibrations and {CHANNELS} speed limits")
    if not frame_s > 0 or not margin > 0:
        raise ValueError(f"frame_s and margin must be positive, got {frame_s!r} and {margin!r}")
    out = []
    for ch, (scale, speed) in enumerate(zip(us_per_deg, max_deg_s)):
        if speed is None or speed == math.inf:
            out.append(0)
            continue
        if not (speed > 0 and math.isfinite(speed)) or not (abs(scale) > 0 and math.isfinite(scale)):
            raise ValueError(f"channel {ch}: us/deg {scale!r} and deg/s {speed!r} must be finite and non-zero")
        us = abs(scale) * speed * frame_s * margin
        out.append(min(0xFFFF, max(1, math.ceil(us - 1e-9))))  # 1e-9: 30.000000000000004 is 30
    return tuple(out)


@dataclass(frozen=True)
class Ack(_Empty):
    """The frame whose SEQ this frame carries was accepted (or was a duplicate of the last one)."""

    TYPE: ClassVar[MsgType] = MsgType.ACK


@dataclass(frozen=True)
class Nak:
    """The frame with this SEQ (0 when the board could not read it) was refused, for ``reason``."""

    reason: int
    TYPE: ClassVar[MsgType] = MsgType.NAK

    def __post_init__(self) -> None:
        if not isinstance(self.reason, int) or not 0 <= self.reason <= 0xFF:
            raise ValueError(f"NAK reason must be a byte, got {self.reason!r}")

    @property
    def reason_name(self) -> str:
        try:
            return NakReason(self.reason).name.lower()
        except ValueError:
            return f"unknown({self.reason})"

    def payload(self) -> bytes:
        return bytes([self.reason])

    @classmethod
    def from_payload(cls, payload: bytes) -> Nak:
        (reason,) = _unpack("<B", payload)
        return cls(reason)


_STATUS_FORMAT = "<6H6HBH5H3BHI"
_STATUS_FORMAT_1_1 = "<6H6HBH5H3BH"  # firmware 1.1 had no revision: decoded with revision None
_STATUS_FORMAT_1_0 = "<6H6HBH5H3B"  # firmware 1.0 had no seq_ref either: decoded with seq_ref None
NO_SEQ_REF = 0xFFFF  # seq_ref on the wire when the board has no sequence reference
STATUS_PAYLOAD_SIZE = struct.calcsize(_STATUS_FORMAT)


@dataclass(frozen=True)
class Status:
    """The board's answer to STATUS_REQ: where the servos are, where they go, and its own link counters."""

    pulses: tuple[int, ...]
    targets: tuple[int, ...]
    flags: int
    watchdog_ms: int
    frames_ok: int
    crc_errors: int
    other_errors: int
    ascii_errors: int
    frame_count: int
    version: tuple[int, int, int]
    # The board's sequence reference (the SEQ of the newest motion frame it applied, see PROTOCOL.md), or
    # None when it has none (after boot, WATCHDOG_CFG or a watchdog trip) or is firmware 1.0.
    seq_ref: int | None = None
    # The git revision the firmware was built from (8 hex digits), None when unknown or before firmware 1.2.
    revision: str | None = None
    TYPE: ClassVar[MsgType] = MsgType.STATUS

    def __post_init__(self) -> None:
        object.__setattr__(self, "pulses", _pulses(self.pulses, "pulses"))
        object.__setattr__(self, "targets", _pulses(self.targets, "targets"))
        if not 0 <= self.flags <= 0xFF:
            raise ValueError(f"flags must be a byte, got {self.flags!r}")
        for name in ("watchdog_ms", "frames_ok", "crc_errors", "other_errors", "ascii_errors", "frame_count"):
            _u16(getattr(self, name), name)
        version = tuple(self.version)
        if len(version) != 3 or not all(isinstance(v, int) and 0 <= v <= 0xFF for v in version):
            raise ValueError(f"version must be three bytes, got {self.version!r}")
        object.__setattr__(self, "version", version)
        if self.seq_ref is not None and not (isinstance(self.seq_ref, int) and 0 <= self.seq_ref <= 0xFF):
            raise ValueError(f"seq_ref must be a SEQ 0..255 or None, got {self.seq_ref!r}")
        if self.revision is not None and not (isinstance(self.revision, str) and len(self.revision) == 8
                                              and all(c in "0123456789abcdef" for c in self.revision)
                                              and self.revision != "00000000"):
            raise ValueError(f"revision must be 8 lower-case hex digits (not all 0) or None, got {self.revision!r}")

    @property
    def moving(self) -> bool:
        return bool(self.flags & StatusFlag.MOVING)

    @property
    def started(self) -> bool:
        return bool(self.flags & StatusFlag.STARTED)

    @property
    def watchdog_enabled(self) -> bool:
        return bool(self.flags & StatusFlag.WATCHDOG_ENABLED)

    @property
    def watchdog_tripped(self) -> bool:
        return bool(self.flags & StatusFlag.WATCHDOG_TRIPPED)

    @property
    def limp(self) -> bool:
        return bool(self.flags & StatusFlag.LIMP)

    @property
    def version_text(self) -> str:
        return ".".join(str(v) for v in self.version)

    @property
    def firmware_text(self) -> str:
        """The version as VER says it: ``1.2.0+1a2b3c4d`` (``+unknown`` outside git; no revision before 1.2)."""
        if self.version < (1, 2, 0):
            return self.version_text
        return f"{self.version_text}+{self.revision or 'unknown'}"

    def payload(self) -> bytes:
        return struct.pack(
            _STATUS_FORMAT,
            *self.pulses,
            *self.targets,
            self.flags,
            self.watchdog_ms,
            self.frames_ok,
            self.crc_errors,
            self.other_errors,
            self.ascii_errors,
            self.frame_count,
            *self.version,
            NO_SEQ_REF if self.seq_ref is None else self.seq_ref,
            0 if self.revision is None else int(self.revision, 16),
        )

    @classmethod
    def from_payload(cls, payload: bytes) -> Status:
        """Reads firmware 1.0 (40 bytes), 1.1 (42) and 1.2 (46); bytes after the known fields are ignored,
        so a later firmware may append fields (PROTOCOL.md: a host ignores what it does not know)."""
        if len(payload) == struct.calcsize(_STATUS_FORMAT_1_0):
            v = _unpack(_STATUS_FORMAT_1_0, payload) + (NO_SEQ_REF, 0)
        elif len(payload) == struct.calcsize(_STATUS_FORMAT_1_1):
            v = _unpack(_STATUS_FORMAT_1_1, payload) + (0,)
        else:
            v = _unpack(_STATUS_FORMAT, payload[:STATUS_PAYLOAD_SIZE])
        return cls(
            pulses=tuple(v[0:6]),
            targets=tuple(v[6:12]),
            flags=v[12],
            watchdog_ms=v[13],
            frames_ok=v[14],
            crc_errors=v[15],
            other_errors=v[16],
            ascii_errors=v[17],
            frame_count=v[18],
            version=(v[19], v[20], v[21]),
            seq_ref=None if v[22] == NO_SEQ_REF else v[22],
            revision=f"{v[23]:08x}" if v[23] else None,
        )

    def to_json(self) -> dict:
        return {
            "pulses": list(self.pulses),
            "targets": list(self.targets),
            "moving": self.moving,
            "started": self.started,
            "watchdog_enabled": self.watchdog_enabled,
            "watchdog_tripped": self.watchdog_tripped,
            "limp": self.limp,
            "watchdog_ms": self.watchdog_ms,
            "frames_ok": self.frames_ok,
            "crc_errors": self.crc_errors,
            "other_errors": self.other_errors,
            "ascii_errors": self.ascii_errors,
            "frame_count": self.frame_count,
            "version": self.version_text,
            "seq_ref": self.seq_ref,
            "revision": self.revision,
        }


Message = Union[SetTargets, Stop, Limp, StatusRequest, Heartbeat, WatchdogConfig, SlewConfig, LimitsRequest,
                LimitsSet, Ack, Nak, Status, Limits]

MESSAGE_CLASSES: dict[int, type] = {
    cls.TYPE: cls
    for cls in (SetTargets, Stop, Limp, StatusRequest, Heartbeat, WatchdogConfig, SlewConfig, LimitsRequest,
                LimitsSet, Ack, Nak, Status, Limits)
}

# Messages that change what the servos do. The transport orders and retries these specially.
MOTION_TYPES = frozenset({MsgType.SET_TARGETS, MsgType.STOP, MsgType.LIMP})


@dataclass(frozen=True)
class Frame:
    """One decoded frame: its sequence number and its message."""

    seq: int
    message: Message


def encode(message: Message, seq: int) -> bytes:
    """The bytes of one frame carrying ``message`` with sequence number ``seq`` (0..255)."""
    if not 0 <= seq <= 0xFF:
        raise ValueError(f"seq must be a byte, got {seq!r}")
    payload = message.payload()
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes([len(payload), seq, int(message.TYPE)]) + payload
    crc = crc16_ccitt(body)
    return bytes([SYNC]) + body + bytes([crc & 0xFF, crc >> 8])


def frame_size(message: Message) -> int:
    """Bytes on the wire for ``message``: the transport uses it to budget ack timeouts by wire time."""
    return OVERHEAD + len(message.payload())


@dataclass
class DecoderStats:
    """What the decoder saw. ``noise_bytes`` are bytes outside any frame (line noise, ASCII, lost sync)."""

    frames: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    type_errors: int = 0
    payload_errors: int = 0
    truncated: int = 0  # partial frames given up by expire(): the rest never came
    noise_bytes: int = 0

    @property
    def dropped(self) -> int:
        return self.crc_errors + self.length_errors + self.type_errors + self.payload_errors + self.truncated


@dataclass
class FrameDecoder:
    """Turns arbitrary chunks of bytes into ``Frame`` objects; never raises on input.

    On a bad frame (length over ``MAX_PAYLOAD``, CRC mismatch, unknown TYPE, payload of the wrong size) the
    decoder drops only the sync byte and searches again from the byte after it: a frame whose length byte was
    corrupted must not swallow the good frame behind it. A candidate that starts inside a frame already
    found bad is counted as noise, not as a second error, so one corrupted frame counts once.
    """

    stats: DecoderStats = field(default_factory=DecoderStats)
    _buffer: bytearray = field(default_factory=bytearray)
    _bad_until: int = 0  # buffer index up to which bytes belong to a frame already counted as bad

    def feed(self, data: bytes) -> list[Frame]:
        self._buffer.extend(data)
        frames: list[Frame] = []
        buf = self._buffer
        pos = 0
        while pos < len(buf):
            if buf[pos] != SYNC:
                nxt = buf.find(SYNC, pos)
                end = len(buf) if nxt < 0 else nxt
                self._count_noise(pos, end)
                pos = end
                continue
            if len(buf) - pos < 2:
                break  # need the length byte (expire() gives up on it when the line goes quiet)
            length = buf[pos + 1]
            if length > MAX_PAYLOAD:
                self._count_bad(pos, pos + 2, "length")
                pos += 1
                continue
            total = OVERHEAD + length
            if len(buf) - pos < total:
                break  # wait for the rest of the frame
            body = bytes(buf[pos + 1 : pos + HEADER_SIZE + length])
            crc = buf[pos + total - 2] | (buf[pos + total - 1] << 8)
            if crc16_ccitt(body) != crc:
                self._count_bad(pos, pos + total, "crc")
                pos += 1
                continue
            frame = self._decode_body(body)
            if isinstance(frame, str):
                self._count_bad(pos, pos + total, frame)
                pos += 1
                continue
            frames.append(frame)
            self.stats.frames += 1
            pos += total
            self._bad_until = max(self._bad_until, pos)
        del buf[:pos]
        self._bad_until = max(0, self._bad_until - pos)
        return frames

    @property
    def partial(self) -> bool:
        """A frame has started and is not complete yet."""
        return bool(self._buffer)

    def expire(self) -> list[Frame]:
        """Give up on the partial frame (the line went quiet) and rescan what follows its sync byte.

        A frame whose length byte was corrupted upward waits for bytes that may never come, and meanwhile
        hides any good frame behind it. The firmware drops such a frame after ~50 ms idle; the transport
        calls this after a similar silence. Returns the frames the rescan found.
        """
        if not self._buffer:
            return []
        if self._bad_until == 0:
            self.stats.truncated += 1
        self.stats.noise_bytes += 1
        del self._buffer[:1]
        self._bad_until = max(0, self._bad_until - 1)
        return self.feed(b"")

    def reset(self) -> None:
        """Forget a partial frame, e.g. after the port was reopened."""
        self._buffer.clear()
        self._bad_until = 0

    @staticmethod
    def _decode_body(body: bytes) -> Frame | str:
        """The frame in a CRC-checked body, or the kind of error ("type" or "payload") that sank it."""
        seq, type_byte, payload = body[1], body[2], body[3:]
        cls = MESSAGE_CLASSES.get(type_byte)
        if cls is None:
            return "type"
        try:
            return Frame(seq, cls.from_payload(payload))
        except ValueError:
            return "payload"

    def _count_noise(self, start: int, end: int) -> None:
        self.stats.noise_bytes += end - start

    def _count_bad(self, start: int, end: int, kind: str) -> None:
        if start < self._bad_until:
            self.stats.noise_bytes += 1  # a false sync inside a frame we already counted
            return
        if kind == "crc":
            self.stats.crc_errors += 1
        elif kind == "length":
            self.stats.length_errors += 1
        elif kind == "type":
            self.stats.type_errors += 1
        else:
            self.stats.payload_errors += 1
        self.stats.noise_bytes += 1  # the sync byte itself
        self._bad_until = end
