"""A stock Lynxmotion SSC-32: ASCII lines out, raw bytes back, nothing acknowledged.

Without acknowledgements a lost byte cannot be resent, so moves are confirmed by polling instead: ``Q`` until
the board answers "done", then ``QP`` for every channel, compared with the targets to the board's 10 us
resolution (a ``confirmed`` event, or a ``mismatch`` fault). Answers are unframed bytes that only make sense
knowing the question, so one question is out at a time, and an answer about an older move never confirms or
refutes the newest one. Everything here runs on the event loop; writes go through the session's writer
thread in order, so the setpoint order needs no further rule (``console.link.send_queue``).
"""

from __future__ import annotations

import time

import serial

from console.link import protocol, ssc32
from console.link.link_types import Ssc32Status
from console.link.send_queue import LIMP, STOP
from console.link.session import LinkOwner, Session

CHANNELS = protocol.CHANNELS
#: After a question timed out, ask nothing for this long (or a poll period, if longer): a late answer then
#: arrives while nothing else is asked, and cannot be read as the answer to the next question.
QUIET_AFTER_TIMEOUT_S = 0.5


class Ssc32Session(Session):
    """A stock SSC-32: lines out, raw bytes back, nothing acknowledged; moves confirmed by Q / QP polling."""

    def __init__(self, link: LinkOwner, port: serial.SerialBase) -> None:
        super().__init__(link, port)
        self.parser = ssc32.ReplyParser()
        # kind, asked at, deadline, and how many moves had been sent then (an answer about an older move
        # must not confirm or refute the newest one)
        self._question: tuple[str, float, float, int] | None = None
        self._moves = 0
        self._confirming = False  # a move was sent and is not confirmed yet
        self._last_poll = 0.0
        self._parser_errors = 0
        self._parser_late = 0
        self._want_pulses = False
        self._moving = False
        self._moving_asked_at = 0.0
        self._quiet_until = 0.0
        self.channels = list(range(CHANNELS))

    async def on_connect(self) -> None:
        await self.write(ssc32.cancel())  # drop any half line the board holds from before
        await self._ask("VER", ssc32.query_version())
        self.queue.restate()

    def on_bytes(self, data: bytes) -> None:
        for reply in self.parser.feed(data):
            self.stats.frames_in += 1
            self.link.board_answered()
            about_move, asked_at = self._moves, time.monotonic()
            if self._question is not None:
                self.stats.record_rtt((time.monotonic() - self._question[1]) * 1000)
                asked_at, about_move = self._question[1], self._question[3]
                self._question = None
            self._on_reply(reply, current=about_move == self._moves, asked_at=asked_at)
        if self.parser.late != self._parser_late:  # answered after all, too late to be trusted: still alive
            self.stats.late_replies += self.parser.late - self._parser_late
            self._parser_late = self.parser.late
            self.link.board_answered()
        if self.parser.errors != self._parser_errors:
            new = self.parser.errors - self._parser_errors
            self._parser_errors = self.parser.errors
            self.stats.decode_errors += new
            self.link.report_fault("decode", f"{new} unexpected byte(s) from the SSC-32")

    def _on_reply(self, reply: ssc32.Reply, current: bool, asked_at: float) -> None:
        """``current``: the question was asked after the newest move was sent, so it can confirm that move."""
        link = self.link
        if isinstance(reply, ssc32.VersionReply):
            link.version = reply.text
        elif isinstance(reply, ssc32.MovingReply):
            self._moving, self._moving_asked_at = reply.moving, asked_at
            if (not reply.moving and self._confirming and current) or link.status_wanted:
                self._want_pulses = True  # a QP follows: the status is complete with it
            pulses = link.last_status.pulses if isinstance(link.last_status, Ssc32Status) else (0,) * CHANNELS
            link.publish_status(Ssc32Status(tuple(pulses), reply.moving), None)
        elif isinstance(reply, ssc32.PulsesReply):
            pulses = tuple(reply.pulses.get(ch, 0) for ch in self.channels)
            # As old as the older of its two questions (the moving flag came from the Q before this QP).
            link.publish_status(Ssc32Status(pulses, self._moving), min(asked_at, self._moving_asked_at))
            if link.status_wanted:
                self.want_status = True  # asked before the caller's request: ask Q and QP again
            if self._confirming and current and link.wire_pulses is not None:
                self._confirm(pulses, link.wire_pulses)

    def _confirm(self, pulses: tuple[int, ...], wanted: list[int]) -> None:
        self._confirming = False
        if all(w == 0 or abs(w - p) < 10 for w, p in zip(wanted, pulses)):
            self.link.emit("confirmed", pulses=list(pulses))
        else:
            self.link.report_fault("mismatch", f"SSC-32 reports {list(pulses)}, sent {wanted}")

    async def _ask(self, kind: str, line: bytes) -> None:
        """Write a query and remember it: the answer is raw bytes that only make sense knowing the question."""
        {"Q": self.parser.expect_moving, "VER": self.parser.expect_version}.get(
            kind, lambda: self.parser.expect_pulses(self.channels)
        )()
        now = time.monotonic()
        reply_bytes = {"Q": 1, "QP": CHANNELS, "VER": 32}[kind]
        wire = self.wire_time(len(line) + reply_bytes) + max(0.0, self._wire_free_at - now)
        self._question = (kind, now, now + self.link.ack_timeout_s + wire, self._moves)
        if await self.write(line):
            self.stats.frames_out += 1

    def next_deadline(self, now: float) -> float:
        deadlines = [now + self.link.status_poll_s, max(now, self._quiet_until)]
        if self._question is not None:
            deadlines.append(self._question[2])
        if self.queue.setpoint is not None:  # held back while the wire is busy: wake when it frees
            deadlines.append(self._wire_free_at - self.link.stream_period_s)
        return min(deadlines)

    async def step(self, now: float) -> None:
        link = self.link
        if self._question is not None and now > self._question[2]:
            self.stats.timeouts += 1
            self.parser.give_up()
            link.report_fault("timeout", f"no answer to {self._question[0]}")
            self._question = None
            # A late answer then arrives while no question is pending and is counted late and dropped.
            self._quiet_until = now + max(link.status_poll_s, QUIET_AFTER_TIMEOUT_S)
        if not await self._send_urgent() or not await self._send_setpoint():
            return
        if self._question is None and time.monotonic() >= self._quiet_until:
            now = time.monotonic()
            self.parser.forget_late()
            if self._want_pulses:
                self._want_pulses = False
                await self._ask("QP", ssc32.query_pulses(self.channels))
            elif self.want_status or now - self._last_poll >= link.status_poll_s:
                self.want_status = False
                self._last_poll = now
                await self._ask("Q", ssc32.query_moving())

    async def _send_urgent(self) -> bool:
        """Stops and limps first; False when a write failed (the port is gone)."""
        while (kind := self.queue.take_urgent()) is not None:
            line = ssc32.stop(self.channels) if kind == STOP else ssc32.limp(self.channels)
            if not await self.write(line * 2):  # twice: unacknowledged, and a damaged line is dropped whole
                self.queue.put_back_urgent(kind)
                return False
            self.stats.frames_out += 1
            if kind == STOP:
                self.stats.stop_written_at = time.monotonic()
            if kind == LIMP:
                self.link.wire_pulses = [0] * CHANNELS
            self._confirming = False
        return True

    async def _send_setpoint(self) -> bool:
        """The waiting group move, once the wire is nearly free (lines pace themselves by the baud rate)."""
        queue = self.queue
        if queue.setpoint is None or self._wire_free_at - time.monotonic() >= self.link.stream_period_s:
            return True
        setpoint = queue.take_setpoint()
        assert setpoint is not None
        if not await self.write(ssc32.group_move(list(setpoint.pulses), setpoint.move_ms or None)):
            queue.put_back(setpoint)
            return False
        self.stats.frames_out += 1
        self.link.wire_pulses = list(setpoint.pulses)
        self._confirming = True
        self._moves += 1
        return True
