"""The project's board (``firmware/PROTOCOL.md``): framed, CRC-checked, every frame acknowledged.

Rules this session keeps:

- **A window of frames in flight.** Several frames may be unacknowledged at once: at most ``window``, and no
  more than ``max_in_flight_ms`` of wire time (but always ``MIN_IN_FLIGHT``, so the wire does not idle while
  ACKs travel back). Bounding by wire time keeps the queue short at 9600 baud while 115200 still gets a pipe
  deep enough for full speed. Stop and limp ignore these limits.
- **Host writes are ordered.** A frame is registered (SEQ, ACK deadline, its place as the newest written)
  and its bytes written in one critical section under ``write_lock``, in the writer thread for frames the
  loop sends and in the streamer thread for ``send_now``; so the order frames were registered in is the order
  they are on the wire, and "the newest frame written" means what it says. In that same critical section a
  setpoint asked before the last one written is dropped (``SendQueue.may_write``), and a retry checks once
  more that it is still the newest frame written before its bytes go out (``_resend``). The loop never takes
  ``write_lock``: a stalled port blocks the writer thread, never the event loop.
- **Retries never reorder motion.** A motion frame (targets, stop, limp) whose ACK is overdue is resent, with
  the same SEQ so the board's duplicate check drops it if it had in fact arrived, only while it is the newest
  frame written; if a newer motion frame followed, it is obsolete and dropped (``superseded``). Keep-alive
  frames (heartbeat, status request) are not sent while a motion frame awaits its ACK, which is what keeps
  the awaited frame the newest, and they are not retried themselves (the next is due soon).
- **A frame is never given up.** After ``retries`` unanswered resends the link reports DEGRADED, but the frame
  is resent more and more slowly, still with its SEQ, so a stop is never lost and nothing is applied twice.
- **The ACK deadline** is ``ack_timeout_ms`` plus the wire time of the bytes still ahead of the frame and of
  their replies: a fixed 40 ms would count a busy 9600 baud queue as timeouts.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from dataclasses import dataclass

import serial

from console.link import protocol
from console.link.send_queue import STOP, QueuedTargets
from console.link.session import LinkOwner, Session

CHANNELS = protocol.CHANNELS
MIN_IN_FLIGHT = 3  # frames always allowed in flight, whatever the baud rate
RESEND_MAX_S = 1.0  # slowest resend of a frame the board keeps not answering
GRACE_S = 0.005  # an overdue ACK with unread input waiting gets this much longer ...
MAX_GRACE = 4  # ... this many times

# What ``_resend`` did with a frame whose ACK was overdue.
WRITTEN, ANSWERED, SUPERSEDED, OVERTAKEN = "written", "answered", "superseded", "overtaken"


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
    setpoint: QueuedTargets | None = None  # what a SET_TARGETS was asked as (to requeue it in its place)
    attempts: int = 1
    grace: int = 0  # times the deadline was extended because unread input was waiting


class BinarySession(Session):
    """The project's board: framed, acknowledged, CRC-checked (see the module docstring for the rules)."""

    def __init__(self, link: LinkOwner, port: serial.SerialBase, seqs: SequenceNumbers) -> None:
        super().__init__(link, port)
        self.seqs = seqs
        self.decoder = protocol.FrameDecoder()
        self._seen = protocol.DecoderStats()
        self.outstanding: dict[int, Outstanding] = {}
        self._order = 0
        self._newest_motion = -1  # order of the newest motion frame written
        self._control: deque[protocol.Message] = deque()  # watchdog config, queued at connect
        now = time.monotonic()
        self._last_write = now
        self._last_poll = now
        self._last_rx = now

    async def on_connect(self) -> None:
        self.decoder.reset()
        self._control.append(protocol.WatchdogConfig(self.link.watchdog_ms))
        if self.link.slew_us_per_frame is not None:
            self._control.append(protocol.SlewConfig(self.link.slew_us_per_frame))
        self.want_status = True
        self.queue.restate()

    # receiving

    def on_bytes(self, data: bytes) -> None:
        self._last_rx = time.monotonic()
        self._deliver(self.decoder.feed(data))

    def _deliver(self, frames: list[protocol.Frame]) -> None:
        for frame in frames:
            self.stats.frames_in += 1
            self._on_frame(frame)
        self._count_decoder()

    def _idle_limit(self) -> float:
        """Silence after which a partial frame from the board is given up.

        Generous on purpose (the firmware uses ~50 ms): on a loaded machine the simulated arm or our reader
        can pause for tens of milliseconds mid-frame, and giving up a frame that was only slow costs a
        resend. The only job of this limit is to free good frames hidden behind a corrupted length.
        """
        return max(self.link.ack_timeout_s, 0.05) + self.wire_time(protocol.OVERHEAD + protocol.MAX_PAYLOAD)

    def _expire_partial(self, now: float, limit: float | None = None) -> None:
        if limit is None:
            limit = self._idle_limit()
        if self.decoder.partial and now - self._last_rx >= limit and not self._input_waiting():
            self._deliver(self.decoder.expire())

    def _count_decoder(self) -> None:
        now, seen = self.decoder.stats, self._seen
        crc = now.crc_errors - seen.crc_errors
        other = (now.dropped - now.crc_errors) - (seen.dropped - seen.crc_errors)  # length, type, size, truncated
        self.stats.noise_bytes += now.noise_bytes - seen.noise_bytes
        self._seen = protocol.DecoderStats(**vars(now))
        if crc:
            self.stats.crc_errors += crc
            self.link.report_fault("crc", f"{crc} corrupt frame(s) from the board")
        if other:
            self.stats.decode_errors += other
            self.link.report_fault("decode", f"{other} malformed frame(s) from the board")

    def _on_frame(self, frame: protocol.Frame) -> None:
        message = frame.message
        link = self.link
        if isinstance(message, protocol.Nak):
            self.stats.naks += 1
            link.board_answered()
            self._on_nak(frame.seq, message)
            return
        if isinstance(message, (protocol.Ack, protocol.Status)):
            if isinstance(message, protocol.Ack):
                self.stats.acks += 1
            with self.lock:
                pending = self.outstanding.pop(frame.seq, None)
            asked_at = pending.first_sent if pending is not None else None
            link.board_answered()
            if pending is None:
                self.stats.late_acks += 1
            elif pending.attempts == 1:  # Karn: a resent frame's RTT is ambiguous
                self.stats.record_rtt((time.monotonic() - pending.first_sent) * 1000)
            if isinstance(message, protocol.Status):
                link.version = message.version_text
                if message.watchdog_tripped:
                    # Not resumed automatically: the arm holds until the engine (or the user) moves it again.
                    link.report_fault("watchdog", f"the firmware held the arm: no frame for {message.watchdog_ms} ms")
                link.publish_status(message, asked_at)
                if link.status_wanted:
                    self.want_status = True  # that one was asked before the caller's request: ask again
            return
        self.stats.decode_errors += 1  # a host->board type coming back: a loop-back or a confused board
        link.report_fault("decode", f"unexpected {type(message).__name__} frame from the board")

    def _on_nak(self, seq: int, nak: protocol.Nak) -> None:
        pending = self.outstanding.get(seq) if seq else None
        self.link.report_fault("nak", f"board refused frame {seq}: {nak.reason_name}")
        if pending is None:
            return  # seq 0: the board could not read the frame; its ack timeout will resend it
        if nak.reason in (protocol.NakReason.CRC, protocol.NakReason.TIMEOUT, protocol.NakReason.LENGTH):
            pending.deadline = 0.0  # treat as timed out now: retried under the usual rules
        elif nak.reason == protocol.NakReason.STALE:
            # An older motion frame reached the board after a newer one (a late retry): the board kept the
            # newer one, as it should. Superseded, like a retry the host itself drops.
            with self.lock:
                self.outstanding.pop(seq, None)
            self.stats.superseded += 1
        else:
            # TYPE / PAYLOAD: the board will never take this frame; resending is pointless.
            with self.lock:
                self.outstanding.pop(seq, None)
            self.link.emit("fault", kind="refused", detail=f"{type(pending.message).__name__}: {nak.reason_name}")

    # sending

    def next_deadline(self, now: float) -> float:
        with self.lock:
            deadlines = [p.deadline for p in self.outstanding.values()]
        if self.decoder.partial:
            deadlines.append(self._last_rx + self._idle_limit())
        if not self.link.heartbeats_paused:
            deadlines.append(self._last_write + self.link.heartbeat_s)
            deadlines.append(self._last_poll + self.link.status_poll_s)
        return min(deadlines) if deadlines else now + 0.25

    async def step(self, now: float) -> None:
        # Let bytes the reader already handed over be decoded first: on a busy machine an ACK can sit in
        # the loop's queue at the moment its deadline passes, and that is not a lost frame.
        await asyncio.sleep(0)
        self._expire_partial(time.monotonic())
        await self._expire(time.monotonic())
        while self.lost is None:
            chosen = self._next_message(time.monotonic())
            if chosen is None:
                return
            if not await self._send(*chosen):
                return

    def _in_flight_bytes(self) -> int:
        with self.lock:
            return sum(len(p.wire) for p in self.outstanding.values())

    def _motion_outstanding(self) -> bool:
        with self.lock:
            return any(p.message.TYPE in protocol.MOTION_TYPES for p in self.outstanding.values())

    def send_now(self, setpoint: QueuedTargets) -> bool:
        """Write a streamed frame from the calling thread (the streamer's); False: not now, the loop takes it.

        Registered and written in one critical section like every frame (module docstring), so no other frame
        comes between its registration and its bytes. Refused, leaving it to the loop's sender, when the port
        is lost or the window of unacknowledged frames is full. True also when it was dropped for being older
        than a setpoint already written: nothing is left to do with it.
        """
        link = self.link
        message = setpoint.message
        with self.write_lock:
            with self.lock:
                if self.lost is not None or link.closed or len(self.outstanding) >= link.window:
                    return False
            try:
                entry = self._write_new(message, setpoint)
            except Exception as exc:
                self.loop.call_soon_threadsafe(self._on_lost, f"write failed: {exc}")
                return False
        if entry is not None:
            self.queue.latency_ms.append((time.monotonic() - entry.first_sent) * 1000)
            self._note_sent(message)
        link.kick()  # the loop's sender learns the new ACK deadline
        return True

    def _next_message(self, now: float) -> tuple[protocol.Message, QueuedTargets | None] | None:
        """Pick what to write next, most important first; None when nothing may go now."""
        link, queue = self.link, self.queue
        urgent = queue.take_urgent()  # stop and limp ignore the window: they must never wait for ACKs
        if urgent is not None:
            return (protocol.Stop() if urgent == STOP else protocol.Limp()), None
        if len(self.outstanding) >= link.window:
            return None
        if len(self.outstanding) >= MIN_IN_FLIGHT and self._in_flight_bytes() * 10 / link.baud >= link.max_in_flight_s:
            return None
        keepalive_ok = not self._motion_outstanding()
        if self._control and keepalive_ok:
            return self._control.popleft(), None
        setpoint = queue.take_setpoint()
        if setpoint is not None:
            return setpoint.message, setpoint
        if not keepalive_ok:
            return None
        if self.want_status or (not link.heartbeats_paused and now - self._last_poll >= link.status_poll_s):
            with self.lock:
                asking = any(isinstance(p.message, protocol.StatusRequest) for p in self.outstanding.values())
            if not asking:
                self.want_status = False
                self._last_poll = now
                return protocol.StatusRequest(), None
        if not link.heartbeats_paused and now - self._last_write >= link.heartbeat_s and not self.outstanding:
            return protocol.Heartbeat(), None
        return None

    def _reply_size(self, message: protocol.Message) -> int:
        if isinstance(message, protocol.StatusRequest):
            return protocol.OVERHEAD + protocol.STATUS_PAYLOAD_SIZE
        return protocol.OVERHEAD

    def _deadline(self, now: float, message: protocol.Message) -> float:
        with self.lock:
            ahead = sum(len(p.wire) for p in self.outstanding.values())
            replies = sum(self._reply_size(p.message) for p in self.outstanding.values())
        wire = self.wire_time(ahead + protocol.frame_size(message) + replies + self._reply_size(message))
        return now + self.link.ack_timeout_s + wire

    def _register(self, message: protocol.Message, now: float, setpoint: QueuedTargets | None) -> Outstanding:
        """Give a frame its SEQ and ACK deadline and count it as the newest written (caller holds both locks)."""
        seq = self.seqs.allocate(self.outstanding)
        wire = protocol.encode(message, seq)
        self._order += 1
        entry = Outstanding(seq, message, wire, now, now, self._deadline(now, message), self._order, setpoint)
        self.outstanding[seq] = entry
        if message.TYPE in protocol.MOTION_TYPES:
            self._newest_motion = self._order
        return entry

    def _write_new(self, message: protocol.Message, setpoint: QueuedTargets | None) -> Outstanding | None:
        """The critical section of a new frame: register and write it as one step; None: a stale setpoint.

        Runs in the writer thread (frames the loop sends) or the streamer's (``send_now``), never on the loop.
        Raises when the port fails (the frame is then unregistered).
        """
        with self.write_lock:
            with self.lock:
                if setpoint is not None and not self.queue.may_write(setpoint.stamp):
                    self.stats.coalesced += 1  # a newer setpoint is on the wire already: this one is moot
                    return None
                entry = self._register(message, time.monotonic(), setpoint)
            try:
                self.port.write(entry.wire)
            except Exception:
                with self.lock:
                    self.outstanding.pop(entry.seq, None)
                raise
            if setpoint is not None:
                self.queue.wrote(setpoint.stamp)
            self._count_frame(len(entry.wire))
        return entry

    def _count_frame(self, nbytes: int) -> None:
        self.count_written(nbytes)
        with self.lock:
            self.stats.frames_out += 1
            self._last_write = time.monotonic()

    async def _send(self, message: protocol.Message, setpoint: QueuedTargets | None) -> bool:
        """Write a frame the loop chose, in the writer thread; False when the port is gone."""
        try:
            entry = await self.in_writer("send", message, self._write_new, message, setpoint)
        except Exception as exc:
            self._on_lost(f"write failed: {exc}")
            self._requeue(message, setpoint)
            return False
        if entry is not None:
            self._note_sent(message)
        return True

    def _note_sent(self, message: protocol.Message) -> None:
        link = self.link
        if isinstance(message, protocol.SetTargets):
            link.wire_pulses = list(message.pulses)
        elif isinstance(message, protocol.Limp):
            link.wire_pulses = [0] * CHANNELS
        elif isinstance(message, protocol.Stop):
            self.want_status = True  # learn where the arm stopped

    def _input_waiting(self) -> bool:
        """Bytes already in the OS buffer that our reader thread has not picked up yet (a busy machine)."""
        try:
            return bool(self.port.in_waiting)
        except Exception:
            return False

    # retrying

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

    def _on_expired(self, entry: Outstanding) -> bool:
        """Decide the fate of a frame whose ACK is overdue (on the loop, holding ``lock``); True: resend it."""
        link = self.link
        if entry.message.TYPE in protocol.MOTION_TYPES and entry.order < self._newest_motion:
            del self.outstanding[entry.seq]
            self.stats.superseded += 1
            return False
        name = f"{type(entry.message).__name__} {entry.seq}"
        if isinstance(entry.message, (protocol.Heartbeat, protocol.StatusRequest)):
            del self.outstanding[entry.seq]
            link.report_fault("timeout", f"no answer to {name}")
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
                        del self.outstanding[entry.seq]
                        self.stats.superseded += 1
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
            self.port.write(entry.wire)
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
        if isinstance(message, (protocol.WatchdogConfig, protocol.SlewConfig)):
            self._control.append(message)
        else:
            self.queue.requeue(message, setpoint)
