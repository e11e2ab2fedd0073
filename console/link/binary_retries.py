"""What the project's board session does with a frame whose ACK is overdue: resend, supersede, or send afresh.

A mixin of ``BinarySession`` (console/link/binary_session.py), split out because it is one idea with rules of
its own, which that module's docstring states with the others:

- **Retries never reorder motion** (``_on_expired``): a motion frame whose ACK is overdue is resent with the
  same SEQ (the board's duplicate check re-ACKs it) only while it is the newest frame written; otherwise it is
  superseded. Keep-alive frames are not retried, but a status request lost while the link still has to learn
  where a stop left the arm is asked again (``want_status``), heartbeats paused or not.
- **A frame is never given up**: after ``retries`` resends the link is DEGRADED, and the frame is resent more
  and more slowly, so a stop is never lost and nothing is applied twice.
- An overdue answer with unread input waiting gets a short grace first: it may be sitting in the kernel's buffer.

It uses the session's state (``outstanding``, ``lock``, ``write_lock``, ``_order``, ``_newest_motion``, the
queue, ``_stopped_at``) and its write helpers; it owns none of its own.
"""

from __future__ import annotations

import math
import time
import threading
from collections import deque
from typing import Any

from console.link import protocol
from console.link.in_flight import Outstanding
from console.link.send_queue import QueuedTargets

__all__ = ["ANSWERED", "OVERTAKEN", "Retries", "SUPERSEDED", "WRITTEN"]

RESEND_MAX_S = 1.0  # slowest resend of a frame the board keeps not answering
GRACE_S = 0.005  # an overdue ACK with unread input waiting gets this much longer ...
MAX_GRACE = 4  # ... this many times

# What ``_resend`` did with a frame whose ACK was overdue.
WRITTEN, ANSWERED, SUPERSEDED, OVERTAKEN = "written", "answered", "superseded", "overtaken"


class Retries:
    """Overdue frames of a ``BinarySession`` (a mixin: module docstring)."""

    link: Any  # session.LinkOwner
    lock: threading.Lock
    write_lock: threading.Lock
    outstanding: dict[int, Outstanding]
    queue: Any  # send_queue.SendQueue
    _control: deque[protocol.Message]
    _order: int
    _newest_motion: int
    _stopped_at: float | None  # a stop was written and no status asked after it has answered yet
    want_status: bool

    async def _expire(self, now: float) -> None:
        with self.lock:
            entries = sorted(self.outstanding.values(), key=lambda e: e.order)
        overdue = [e for e in entries if 0 < e.deadline <= now]
        if overdue and self._input_waiting():
            # The answer may be sitting in the kernel's buffer: give the reader a moment (a few times at
            # most) rather than count a timeout and resend.
            for entry in overdue:
                if entry.grace < MAX_GRACE:
                    entry.grace += 1
                    entry.deadline = now + GRACE_S
        if any(e.deadline <= now for e in entries):
            # An answer is overdue and a partial frame has stalled: it may be a reply whose length byte was
            # corrupted upward, waiting for bytes that are not coming and hiding the answers behind it (every
            # resend's ACK too). A frame really still arriving gets a byte every byte time, so a short
            # silence is enough to tell.
            self._expire_partial(now, limit=0.005 + self.wire_time(4))
        for entry in entries:
            if entry.deadline > now or self.outstanding.get(entry.seq) is not entry:
                continue
            if entry.deadline > 0:
                self.stats.timeouts += 1
            with self.lock:
                resend = self._on_expired(entry)
            if not resend:
                continue
            try:
                outcome = await self.in_writer("resend", entry.message, self._resend, entry)
            except Exception as exc:
                self._on_lost(f"write failed: {exc}")
                return
            self._after_resend(entry, outcome)

    def _supersede(self, entry: Outstanding) -> None:
        """A newer motion frame followed: never resent, but in flight until the board answers past it."""
        entry.superseded = True
        entry.deadline = math.inf
        self.stats.superseded += 1

    def _on_expired(self, entry: Outstanding) -> bool:
        """Decide the fate of a frame whose ACK is overdue (on the loop, holding ``lock``); True: resend it."""
        link = self.link
        if entry.message.TYPE in protocol.MOTION_TYPES and entry.order < self._newest_motion:
            self._supersede(entry)
            return False
        name = f"{type(entry.message).__name__} {entry.seq}"
        if isinstance(entry.message, (protocol.Heartbeat, protocol.StatusRequest)):
            del self.outstanding[entry.seq]
            link.report_fault("timeout", f"no answer to {name}")
            if isinstance(entry.message, protocol.StatusRequest) and self._stopped_at is not None:
                self.want_status = True  # where the arm stopped is still to learn: ask again, heartbeats or not
            return False
        if entry.order == self._order:
            return True  # the newest frame written: resent by _resend, which checks that again
        self._overtaken(entry)
        return False

    def _resend(self, entry: Outstanding) -> str:
        """The critical section of a retry (writer thread): write ``entry`` again if it is still the newest.

        Same bytes, same SEQ: if the frame did arrive and only its ACK was lost, the board's duplicate check
        re-ACKs it without applying it twice. That is only safe while no other frame followed it: between the
        loop's decision and this moment the streamer thread may have written a newer setpoint, and the board
        would apply this older one after it. So the check is made again here, under ``write_lock``, where no
        frame can slip in before these bytes.
        """
        link = self.link
        with self.write_lock:
            with self.lock:
                if self.outstanding.get(entry.seq) is not entry:
                    return ANSWERED  # its ACK arrived while it waited for the writer
                if entry.order != self._order:
                    if entry.message.TYPE in protocol.MOTION_TYPES and entry.order < self._newest_motion:
                        self._supersede(entry)
                        return SUPERSEDED
                    return OVERTAKEN
                now = time.monotonic()
                entry.attempts += 1
                entry.last_sent = now
                entry.deadline = self._deadline(now, entry.message)
                self.stats.retries += 1
                beyond = entry.attempts - 1 - link.retries
                if beyond > 0:  # degraded: resent more and more slowly, never given up (a stop must not be)
                    entry.deadline += min(RESEND_MAX_S, link.ack_timeout_s * 2**beyond)
            self._write_frame(entry)
            self._count_frame(len(entry.wire))
        return WRITTEN

    def _after_resend(self, entry: Outstanding, outcome: str) -> None:
        """Back on the loop: say what the retry did (faults are emitted on the loop only)."""
        if outcome == OVERTAKEN:
            with self.lock:
                if self.outstanding.get(entry.seq) is entry:
                    self._overtaken(entry)
            return
        if outcome != WRITTEN:
            return
        name = f"{type(entry.message).__name__} {entry.seq}"
        beyond = entry.attempts - 1 - self.link.retries
        if beyond <= 0:
            self.link.report_fault("timeout", f"no ACK for {name}: resending")
        elif beyond == 1:
            self.link.report_fault("lost", f"{name} unacknowledged after {entry.attempts - 1} tries; still resending")

    def _overtaken(self, entry: Outstanding) -> None:
        """A frame whose ACK is overdue and which newer frames followed, but no newer motion frame.

        Only a control frame (the watchdog configuration, idempotent) or a motion frame overtaken by a
        keep-alive gets here; resending it with its SEQ could reorder it, so it is sent afresh from the queue.
        """
        del self.outstanding[entry.seq]
        name = f"{type(entry.message).__name__} {entry.seq}"
        self.link.report_fault("timeout", f"no ACK for {name}; newer frames followed, sending it afresh")
        self._requeue(entry.message, entry.setpoint)

    def _requeue(self, message: protocol.Message, setpoint: QueuedTargets | None) -> None:
        """Put a message that never got through back in line, as a fresh frame."""
        if isinstance(message, (protocol.WatchdogConfig, protocol.SlewConfig, protocol.LimitsRequest,
                                protocol.LimitsSet)):
            self._control.append(message)
        else:
            self.queue.requeue(message, setpoint)
