"""The frames a binary session has written and not yet seen answered, and the answers that come back.

Plain records, no I/O: ``SequenceNumbers`` hands out SEQs, ``Outstanding`` is one frame in flight (with its
ACK deadline, its stall deadline and whether it was superseded), ``Answer`` is a frame from the board as the
reader thread matched it. The rules that use them are in ``console.link.binary_session``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from console.link import protocol
from console.link.send_queue import QueuedTargets


class SequenceNumbers:
    """SEQ values for the binary frames, never 0 (the board's "unknown" in a NAK), kept across reconnects.

    Continuing the count after a reconnect matters: the board drops a frame with the SEQ and TYPE of the last
    one it accepted as a duplicate, and a new session starting again at 1 could repeat exactly that.
    """

    def __init__(self) -> None:
        self._next = 1

    def allocate(self, in_use: dict[int, object]) -> int:
        while True:
            seq = self._next
            self._next = 1 if seq >= 255 else seq + 1
            if seq not in in_use:
                return seq


@dataclass
class Outstanding:
    """A binary frame written and not yet acknowledged."""

    seq: int
    message: protocol.Message
    wire: bytes
    first_sent: float
    last_sent: float
    deadline: float
    order: int  # increasing with every write, to know which frame is the newest
    stall_at: float = math.inf  # no answer at all by then (and since ``stall_s``): the board stalled
    answer_by: float = math.inf  # the first ACK deadline (``deadline`` moves with resends; this does not)
    setpoint: QueuedTargets | None = None  # what a SET_TARGETS was asked as (to requeue it in its place)
    attempts: int = 1
    grace: int = 0  # times the deadline was extended because unread input was waiting
    superseded: bool = False  # given up for a newer motion frame: not resent, still counted in flight
    written_at: float = 0.0  # time.monotonic() when its bytes last reached the OS


@dataclass(frozen=True)
class Answer:
    """A frame from the board as the reader thread matched it: what it answers and how it was judged.

    ``verdict``: ``"answer"`` (to a frame awaited), ``"late"`` (to one sent recently but no longer awaited:
    resent, superseded, a duplicate), ``"unknown"`` (a SEQ never sent: a protocol error), ``"nak"``,
    ``"other"`` (a frame type the board should not send).
    """

    frame: protocol.Frame
    pending: Outstanding | None
    verdict: str
