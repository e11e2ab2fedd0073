"""The SSC-32 ASCII subset the stock Lynxmotion board and our own firmware both understand.

Commands are text lines ending in CR:

- ``#<ch>P<pw>[S<us/s>]... [T<ms>]`` a group move: every channel on the line starts and ends together;
- ``Q`` answers ``.`` (move done) or ``+`` (still moving);
- ``QP<ch>`` answers one byte per queried servo, the pulse width / 10 (several may share one line);
- ``STOP <ch>`` holds a channel where it is; ``#<ch>P0`` turns its output off (limp);
- ``VER`` answers a version line; ESC (0x1B) cancels a half-typed line.

The replies carry no framing (``Q`` and ``QP`` answer raw bytes), so a reader must know what it asked:
``ReplyParser`` is told each expected reply, in order, and matches the byte stream against that queue.
Pure core: no pyserial.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

CR = b"\r"
ESC = b"\x1b"
MAX_CHANNEL = 31
# The pulse range the SSC-32 accepts; 0 means "output off". Per-channel safety limits live in the arm model.
MIN_PULSE = 500
MAX_PULSE = 2500


def _check_channel(ch: int) -> int:
    if not isinstance(ch, int) or not 0 <= ch <= MAX_CHANNEL:
        raise ValueError(f"SSC-32 channel must be 0..{MAX_CHANNEL}, got {ch!r}")
    return ch


def _check_pulse(pw: int) -> int:
    if not isinstance(pw, int) or not (pw == 0 or MIN_PULSE <= pw <= MAX_PULSE):
        raise ValueError(f"SSC-32 pulse must be 0 (off) or {MIN_PULSE}..{MAX_PULSE} us, got {pw!r}")
    return pw


def group_move(
    pulses_by_channel: Sequence[int] | dict[int, int],
    move_ms: int | None = None,
    speeds: dict[int, int] | None = None,
) -> bytes:
    """One group-move line. ``pulses_by_channel`` is a list (index = channel) or a {channel: pulse} dict.

    ``move_ms`` is the ``T`` time for the whole group; ``speeds`` optional ``S`` limits in us/s per channel.
    """
    items = pulses_by_channel.items() if isinstance(pulses_by_channel, dict) else enumerate(pulses_by_channel)
    parts = []
    for ch, pw in sorted(items):
        part = f"#{_check_channel(ch)}P{_check_pulse(pw)}"
        if speeds and ch in speeds:
            part += f"S{int(speeds[ch])}"
        parts.append(part)
    if not parts:
        raise ValueError("a group move needs at least one channel")
    if move_ms is not None:
        if not isinstance(move_ms, int) or not 0 <= move_ms <= 65535:
            raise ValueError(f"move time must be 0..65535 ms, got {move_ms!r}")
        parts.append(f"T{move_ms}")
    return "".join(parts).encode("ascii") + CR


def limp(channels: Sequence[int]) -> bytes:
    """Turn the given channels' outputs off in one line."""
    return group_move({ch: 0 for ch in channels})


def stop(channels: Sequence[int]) -> bytes:
    """``STOP <ch>`` for every channel on one line, so they all hold in the same servo frame.

    A line with a corrupted byte is discarded whole by the board; nothing acknowledges it, so the transport
    sends a stop line twice.
    """
    if not channels:
        raise ValueError("stop at least one channel")
    return " ".join(f"STOP {_check_channel(ch)}" for ch in channels).encode("ascii") + CR


def query_moving() -> bytes:
    return b"Q" + CR


def query_pulses(channels: Sequence[int]) -> bytes:
    """Ask for several pulse widths in one line; the answer is one byte per channel, in this order."""
    if not channels:
        raise ValueError("query at least one channel")
    return "".join(f"QP{_check_channel(ch)}" for ch in channels).encode("ascii") + CR


def query_version() -> bytes:
    return b"VER" + CR


def cancel() -> bytes:
    """ESC: the board discards whatever partial line it holds (used after reconnecting)."""
    return ESC


# --- parsing commands (what a board receives) -------------------------------------------------------


@dataclass(frozen=True)
class GroupMove:
    pulses: dict[int, int]
    move_ms: int | None = None
    speeds: dict[int, int] = field(default_factory=dict)


def parse_command(line: bytes | str) -> GroupMove | tuple[str, int | list[int] | None]:
    """Parse one command line (without CR) the way the board reads it: case and spaces are free.

    Returns a ``GroupMove`` or ``(name, arg)`` for ``Q``, ``QP`` (list of channels), ``STOP`` (a channel, or
    a list of them when several share the line) and ``VER``. Raises ValueError on anything else. Used by tests and the fault proxy to read the wire.
    """
    text = (line.decode("ascii", "replace") if isinstance(line, bytes) else line).upper().replace(" ", "")
    text = text.rstrip("\r")
    if text == "Q":
        return ("Q", None)
    if text == "VER":
        return ("VER", None)
    if text.startswith("STOP"):
        channels = [int(part) for part in text.split("STOP")[1:]]
        return ("STOP", channels[0] if len(channels) == 1 else channels)
    if text.startswith("QP"):
        channels = [int(part) for part in text.split("QP")[1:]]
        return ("QP", channels)
    if not text.startswith("#"):
        raise ValueError(f"not an SSC-32 command: {text!r}")
    body, _, tail = text.partition("T")
    move_ms = int(tail) if tail else None
    pulses: dict[int, int] = {}
    speeds: dict[int, int] = {}
    for item in body.split("#")[1:]:
        ch_text, _, rest = item.partition("P")
        pw_text, _, speed_text = rest.partition("S")
        ch = int(ch_text)
        pulses[ch] = int(pw_text)
        if speed_text:
            speeds[ch] = int(speed_text)
    return GroupMove(pulses, move_ms, speeds)


# --- parsing replies (what the host receives) -------------------------------------------------------


@dataclass(frozen=True)
class MovingReply:
    moving: bool


@dataclass(frozen=True)
class PulsesReply:
    """Pulse widths by queried channel; the board reports them to 10 us."""

    pulses: dict[int, int]


@dataclass(frozen=True)
class VersionReply:
    text: str


Reply = MovingReply | PulsesReply | VersionReply


@dataclass
class _Question:
    kind: str  # "Q", "QP" or "VER"
    channels: list[int] | None = None  # QP only
    late: bool = False  # given up on: an answer that still comes is dropped


@dataclass
class ReplyParser:
    """Matches raw reply bytes against the queue of questions asked, never raising on input.

    Call ``expect_moving()``, ``expect_pulses(channels)`` or ``expect_version()`` when a query is sent;
    ``feed(data)`` returns the completed replies. A ``Q`` answer that is neither ``.`` nor ``+``, or bytes
    nobody asked for, are counted in ``errors`` and dropped.

    When the board is slow to answer (the transport decides when it is too slow), ``give_up()`` marks every
    pending question late: an answer that still comes is counted in ``late`` and dropped, because what it
    says may be stale, but it is no garbage either. ``forget_late()`` then ends the wait before the next
    question, so a later answer lines up with the question it answers.
    """

    errors: int = 0
    late: int = 0
    _queue: deque[_Question] = field(default_factory=deque)
    _partial: bytearray = field(default_factory=bytearray)

    @property
    def pending(self) -> int:
        return len(self._queue)

    def expect_moving(self) -> None:
        self._queue.append(_Question("Q"))

    def expect_pulses(self, channels: Sequence[int]) -> None:
        self._queue.append(_Question("QP", list(channels)))

    def expect_version(self) -> None:
        self._queue.append(_Question("VER"))

    def give_up(self) -> None:
        """Stop waiting for the pending answers; any that still arrive are counted late, not delivered."""
        for question in self._queue:
            question.late = True

    def forget_late(self) -> None:
        """The late answers had their chance: forget the questions, and any half answer, they left behind."""
        if self._queue and self._queue[0].late:
            self._partial.clear()
        self._queue = deque(q for q in self._queue if not q.late)

    def feed(self, data: bytes) -> list[Reply]:
        replies: list[Reply] = []
        for byte in data:
            question = self._queue[0] if self._queue else None
            reply = self._feed_byte(byte)
            if reply is None:
                continue
            if question is not None and question.late:
                self.late += 1
            else:
                replies.append(reply)
        return replies

    def _feed_byte(self, byte: int) -> Reply | None:
        if not self._queue:
            self.errors += 1  # nobody asked: noise
            return None
        kind, channels = self._queue[0].kind, self._queue[0].channels
        if kind == "Q":
            self._queue.popleft()
            if byte in b".+":
                return MovingReply(byte == ord("+"))
            self.errors += 1
            return None
        if kind == "QP":
            self._partial.append(byte)
            if len(self._partial) < len(channels):
                return None
            pulses = {ch: value * 10 for ch, value in zip(channels, self._partial)}
            self._partial.clear()
            self._queue.popleft()
            return PulsesReply(pulses)
        # VER: a text line ending in CR (a LF after it is tolerated as noise-free whitespace)
        if byte in b"\r\n":
            if not self._partial:
                return None
            text = self._partial.decode("ascii", "replace").strip()
            self._partial.clear()
            self._queue.popleft()
            return VersionReply(text)
        self._partial.append(byte)
        return None
