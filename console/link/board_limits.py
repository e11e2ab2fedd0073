"""Asking the project's board for its pulse limits and storing new ones: the requests that wait for an answer.

``BinarySession.read_limits`` / ``write_limits`` (and ``ArmLink``'s wrappers) queue a LIMITS_REQ or LIMITS_SET
like any other control frame (retried with the same SEQ while it is the newest frame written, resent afresh
when overtaken) and wait here for the board's own answer: a LIMITS reply, an ACK, or a NAK. What the caller
gets is what the board said, never what was written: a LIMITS_SET is only done once the board ACKed it (it
ACKs after its EEPROM read back the record), and ``write_limits`` then reads the limits back so the caller
sees the table the board has in force.

Plain asyncio futures resolved on the loop (``BinarySession._on_answers``); no I/O of its own.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from collections import deque
from collections.abc import Sequence
from typing import Any

from console.link import protocol
from console.link.in_flight import Answer

#: A LIMITS_SET writes up to 28 EEPROM bytes at about 4 ms each on the PIC (its main loop waits for each),
#: so its ACK comes this much later than a frame's usual answer. Also counted for frames written behind it.
EEPROM_WRITE_S = 0.15


class NoBoardLimits(Exception):
    """The link cannot carry limits frames now: no session, or an SSC-32 board (which has no such thing)."""


class LimitsRefused(Exception):
    """The board NAKed a LIMITS_REQ or LIMITS_SET; nothing changed on the board.

    ``reason`` is the NAK byte: ``NakReason.LIMITS`` (wider than the compiled bounds, or min >= max),
    ``POSITION`` (a servo that is on sits or goes outside the new window: move it inside first), ``EEPROM``
    (the EEPROM did not keep the record), ``TYPE`` (firmware older than 1.2, which has no EEPROM limits).
    """

    def __init__(self, message: protocol.Message, reason: int) -> None:
        self.message = message
        self.reason = reason
        self.reason_name = protocol.Nak(reason).reason_name
        super().__init__(f"the board refused {type(message).__name__}: {self.reason_name}")


@dataclass
class LimitsRequests:
    """The limits frames waiting for the board's answer, matched by identity with the frame's message."""

    _waiting: list[tuple[protocol.Message, asyncio.Future]] = field(default_factory=list)

    def add(self, message: protocol.Message) -> asyncio.Future:
        future = asyncio.get_running_loop().create_future()
        self._waiting.append((message, future))
        return future

    def forget(self, future: asyncio.Future) -> None:
        self._waiting = [(m, f) for m, f in self._waiting if f is not future]

    def answered(self, asked: protocol.Message, reply: protocol.Message) -> bool:
        """The board answered ``asked`` with ``reply`` (on the loop); True when a waiter took it."""
        for message, future in self._waiting:
            if message is asked:
                self.forget(future)
                if future.done():
                    return True
                if isinstance(reply, protocol.Nak):
                    future.set_exception(LimitsRefused(asked, reply.reason))
                else:
                    future.set_result(reply)
                return True
        return False

    def fail_all(self, reason: str) -> None:
        """The session ended (port lost, link closed): nobody will answer these."""
        waiting, self._waiting = self._waiting, []
        for _, future in waiting:
            if not future.done():
                future.set_exception(ConnectionError(reason))


# NAKs that say the frame did not arrive whole: it is retried under the usual rules, it is no answer.
RETRIED_NAKS = frozenset({protocol.NakReason.CRC, protocol.NakReason.TIMEOUT, protocol.NakReason.LENGTH})


class BoardLimits:
    """``BinarySession``'s public limits methods (a mixin: it uses the session's control queue and loop)."""

    _control: deque[protocol.Message]
    _limits: LimitsRequests
    link: Any
    lost: str | None

    async def read_limits(self, table: int = protocol.LimitsTable.IN_FORCE, timeout: float = 2.0) -> protocol.Limits:
        """The board's table of (min, max) pulse windows: the limits in force, or its compiled bounds.

        Raises ``LimitsRefused`` when the board NAKs (``TYPE``: firmware before 1.2), TimeoutError without an
        answer, ConnectionError when the session ends first.
        """
        reply = await self._ask(protocol.LimitsRequest(table), timeout)
        assert isinstance(reply, protocol.Limits)
        return reply

    async def write_limits(self, windows: Sequence[Sequence[int]], timeout: float = 3.0) -> protocol.Limits:
        """Store six (min, max) windows in the board's EEPROM; returns the limits the board then has in force.

        Done only when the board ACKed (after its EEPROM read the record back); a NAK raises ``LimitsRefused``
        with nothing changed (wider than the compiled bounds, a servo outside its new window, an EEPROM
        failure). The returned table is read back from the board, not echoed from ``windows``.
        """
        await self._ask(protocol.LimitsSet(windows), timeout)
        return await self.read_limits(timeout=timeout)

    async def _ask(self, message: protocol.Message, timeout: float) -> protocol.Message:
        if self.lost is not None:
            raise ConnectionError(self.lost)
        future = self._limits.add(message)
        self._control.append(message)
        self.link.kick()
        try:
            return await asyncio.wait_for(future, timeout)
        finally:
            self._limits.forget(future)

    def _limits_answer(self, answer: Answer) -> bool:
        """Hand the answer to a limits frame to its waiter; a NAK the frame is retried after is no answer."""
        message = answer.frame.message
        if answer.pending is None or answer.verdict not in ("answer", "late", "nak"):
            return False
        if isinstance(message, protocol.Nak) and message.reason in RETRIED_NAKS:
            return False
        return self._limits.answered(answer.pending.message, message)


def wants_board_time(message: protocol.Message) -> float:
    """Extra seconds the board needs before it answers ``message`` (beyond the wire and its usual turnaround)."""
    return EEPROM_WRITE_S if isinstance(message, protocol.LimitsSet) else 0.0
