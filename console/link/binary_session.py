"""The project's board (``firmware/PROTOCOL.md``): framed, CRC-checked, every frame acknowledged.

The rules, as docs/link.md states them for users, and where each lives here:

- **Bytes in flight are bounded by what the board answered** (``_next_message``, ``send_now``): at most
  ``window`` frames and ``max_in_flight_ms`` of wire time (but always ``MIN_IN_FLIGHT``). A superseded frame
  counts until the board answers it or a frame written after it (``_forget_superseded_before``).
- **A late answer pauses new setpoints** (``_answer_overdue``): a board that falls silent is fed only what was
  written before its first ACK deadline passed, not a backlog to replay when it wakes; a pty, and a USB
  adapter's FIFO, cannot take back bytes once handed over.
- **A silent board is a stall** (``_check_stall``, in the link thread): no answer at all for ``stall_s`` with
  frames unanswered. Only stop and limp are written until the board answers (``_end_stall``); the owner stops
  the motion (``ArmLink.on_stall``) and re-reads the board when it answers (``on_resume``).
- **Stop first** (``_write_frame``): a STOP or LIMP, new or resent, first discards what the OS still holds for
  the wire. A frame cut in two fails its CRC at the firmware, which rescans for the next sync byte.
- **Answers are matched in the reader thread** (``received``, ``_match``) under ``lock``, then reported on the
  loop (``_on_answers``); **heartbeats come from the link thread** (``_keep_alive``): a busy loop can neither
  starve the watchdog nor make a live board look silent. Status polls stay on the loop.
- **An answer to a SEQ never sent is a protocol error** (``_unknown``): it never brings the link UP.
- **Host writes are ordered** (``_write_new``, ``_resend``): a frame is registered and written in one critical
  section under ``write_lock``, in whichever thread writes it (the writer thread for the loop's frames, the
  streamer's for ``send_now``, the link thread for heartbeats). A streamed frame is registered a few ms
  before its deadline and put on the port by the frame writer process (console/link/frame_writer.py) while
  the streamer holds ``write_lock``, so nothing registered after it reaches the wire before it; a setpoint asked before the last one written
  is dropped there, and a retry re-checks there that it is still the newest frame written. The loop never
  takes ``write_lock``: a stalled port blocks the writer thread, never the event loop.
- **Retries never reorder motion** (``_on_expired``, in console/link/binary_retries.py): a motion frame whose ACK is overdue is resent with the
  same SEQ (the board's duplicate check re-ACKs it) only while it is the newest frame written; otherwise it is
  superseded. Keep-alive frames are not sent while a motion frame awaits its ACK, and are not retried.
- **A frame is never given up**: after ``retries`` resends the link is DEGRADED, and the frame is resent more
  and more slowly, so a stop is never lost and nothing is applied twice.
- **The ACK deadline** (``_deadline``) is ``ack_timeout_ms`` plus the wire time of the bytes ahead of the frame
  and of their replies: a fixed 40 ms would count a busy 9600 baud queue as timeouts.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Literal

import serial

from console.link import protocol
from console.link.binary_retries import Retries
from console.link.frame_writer import FrameDropped, FrameWriter, start_frame_writer
from console.link.board_limits import RETRIED_NAKS, BoardLimits, LimitsRequests, wants_board_time
from console.link.in_flight import Answer, Outstanding, SequenceNumbers
from console.link.send_queue import STOP, QueuedTargets
from console.link.session import LinkOwner, Session

CHANNELS = protocol.CHANNELS
MIN_IN_FLIGHT = 3  # frames always allowed in flight, whatever the baud rate
KEEPALIVE_TICK_S = 0.01  # how often the link thread checks for a stall and a heartbeat due
RECENT_SEQS = 128  # an answer to a SEQ written within the last this many frames is ours (late, maybe)
PROTOCOL_ERRORS_DEGRADE = 3  # answers to SEQs never sent before the link is called DEGRADED


class BinarySession(BoardLimits, Retries, Session):
    """The project's board: framed, acknowledged, CRC-checked (see the module docstring for the rules)."""

    def __init__(self, link: LinkOwner, port: serial.SerialBase, seqs: SequenceNumbers) -> None:
        super().__init__(link, port)
        self.seqs = seqs
        self.decoder = protocol.FrameDecoder()  # fed in the reader thread, under ``lock``
        self._seen = protocol.DecoderStats()
        self.outstanding: dict[int, Outstanding] = {}
        self._order = 0
        self._newest_motion = -1  # order of the newest motion frame written
        self._sent_seqs: dict[int, int] = {}  # SEQ -> order of the frame last written with it
        self._control: deque[protocol.Message] = deque()  # watchdog and slew config at connect; limits frames
        self._limits = LimitsRequests()  # limits frames waiting for the board's answer (``read_limits``)
        #: Why nothing but stop and limp is written now (the board fell silent); None while it answers.
        self.stalled: str | None = None
        self._stalled_since = 0.0
        self._answered = False  # the board answered in this session: only then can it stall
        #: When a STOP went out with no setpoint after it: the flush before it may have discarded setpoints
        #: still in the OS buffer, so the board's next status says where it really holds (see _on_status).
        self._stopped_at: float | None = None
        now = time.monotonic()
        self._last_write = now
        self._last_poll = now
        self._last_rx = now
        self._last_answer = now  # the board's latest answer to a frame of ours
        self._keeper_stop = threading.Event()
        self.writer: FrameWriter | None = None  # streamed frames go through it once the session runs
        self._keeper = threading.Thread(target=self._keep_alive, name="armlink-keepalive", daemon=True)

    def start_threads(self) -> None:
        super().start_threads()
        self.writer = start_frame_writer(self.port)
        self._keeper.start()

    async def shutdown(self) -> None:
        self._keeper_stop.set()
        writer, self.writer = self.writer, None
        if writer is not None:
            await asyncio.to_thread(self._close_writer, writer)
        self._limits.fail_all(self.lost or "the link closed")
        await super().shutdown()

    def _close_writer(self, writer: FrameWriter) -> None:
        """Not while it writes a frame (the write lock): a port that stopped draining holds it up to the
        port's write timeout, which is why this runs in a thread and not on the loop."""
        with self.write_lock:
            writer.close()

    async def on_connect(self) -> None:
        with self.lock:
            self.decoder.reset()
        self._control.append(protocol.WatchdogConfig(self.link.watchdog_ms))
        if self.link.slew_us_per_frame is not None:
            self._control.append(protocol.SlewConfig(self.link.slew_us_per_frame))
        self.want_status = True
        self.queue.restate()

    # receiving: matched in the reader thread, reported on the loop

    def received(self, data: bytes) -> None:
        now = time.monotonic()
        with self.lock:
            self.stats.bytes_in += len(data)
            self._last_rx = now
            answers = [self._match(frame, now) for frame in self.decoder.feed(data)]
            silent = self._end_stall(now, answers)
        self.loop.call_soon_threadsafe(self._on_answers, answers, silent)

    def _match(self, frame: protocol.Frame, now: float) -> Answer:
        """Pair a frame from the board with the frame of ours it answers (reader thread, holding ``lock``)."""
        self.stats.frames_in += 1
        message = frame.message
        if isinstance(message, protocol.Nak):
            self.stats.naks += 1
            pending = self.outstanding.get(frame.seq) if frame.seq else None
            if frame.seq and pending is None and not self._recently_sent(frame.seq):
                return self._unknown(frame)
            self._last_answer, self._answered = now, True
            if pending is not None:
                self._decide_nak(pending, message)
            return Answer(frame, pending, "nak")
        if not isinstance(message, (protocol.Ack, protocol.Status, protocol.Limits)):
            self.stats.decode_errors += 1  # a host->board type coming back: a loop-back or a confused board
            return Answer(frame, None, "other")
        if isinstance(message, protocol.Ack):
            self.stats.acks += 1
        pending = self.outstanding.pop(frame.seq, None)
        if pending is None and not self._recently_sent(frame.seq):
            return self._unknown(frame)
        self._last_answer = now
        if pending is None or pending.superseded:
            self.stats.late_acks += 1
            verdict = "late"
        else:
            verdict = "answer"
            if pending.attempts == 1:  # Karn: a resent frame's RTT is ambiguous
                self.stats.record_rtt((now - pending.first_sent) * 1000)
        self._answered = True
        if pending is not None:
            self._forget_superseded_before(pending.order)
        return Answer(frame, pending, verdict)

    def _unknown(self, frame: protocol.Frame) -> Answer:
        self.stats.protocol_errors += 1
        return Answer(frame, None, "unknown")

    def _recently_sent(self, seq: int) -> bool:
        return self._sent_seqs.get(seq, -RECENT_SEQS) > self._order - RECENT_SEQS

    def _forget_superseded_before(self, order: int) -> None:
        """The board answered the frame written ``order``-th: every superseded frame before it is behind it."""
        for seq in [s for s, e in self.outstanding.items() if e.superseded and e.order < order]:
            del self.outstanding[seq]

    def _decide_nak(self, pending: Outstanding, nak: protocol.Nak) -> None:
        """What a NAK means for the frame it names (reader thread, holding ``lock``)."""
        if nak.reason in RETRIED_NAKS:
            pending.deadline = 0.0  # treat as timed out now: retried under the usual rules
            return
        # STALE: an older motion frame reached the board after a newer one (a late retry) and the board kept
        # the newer one, as it should: superseded. TYPE / PAYLOAD: the board will never take this frame.
        del self.outstanding[pending.seq]
        if nak.reason == protocol.NakReason.STALE:
            self.stats.superseded += 1

    def _end_stall(self, now: float, answers: list[Answer]) -> float | None:
        """The board answered while stalled: writing may go on. How long it was silent; None if not stalled."""
        if self.stalled is None or not any(a.verdict in ("answer", "late", "nak") for a in answers):
            return None
        self.stalled = None
        return now - self._stalled_since

    def _on_answers(self, answers: list[Answer], silent_s: float | None) -> None:
        """Back on the loop: the events and the state changes the answers call for."""
        if self.lost is not None:
            return
        link = self.link
        for answer in answers:
            message = answer.frame.message
            if answer.verdict == "unknown":
                link.report_fault("protocol", f"the board answered SEQ {answer.frame.seq} with a "
                                  f"{type(message).__name__}, but no frame was sent with it",
                                  degrade=self.stats.protocol_errors >= PROTOCOL_ERRORS_DEGRADE)
                continue
            if answer.verdict == "other":
                link.report_fault("decode", f"unexpected {type(message).__name__} frame from the board")
                continue
            link.board_answered()
            if self._limits_answer(answer):
                continue  # a limits frame's answer: its caller reports it, it is not a link fault
            if isinstance(message, protocol.Nak):
                self._report_nak(answer.frame.seq, message, answer.pending)
            elif isinstance(message, protocol.Status):
                self._on_status(message, answer.pending)
        if silent_s is not None:
            link.on_resume(silent_s)
        self._count_decoder()
        link.kick()

    def _on_status(self, status: protocol.Status, pending: Outstanding | None) -> None:
        link = self.link
        link.version = status.version_text
        if status.watchdog_tripped:
            # Not resumed automatically: the arm holds until the engine (or the user) moves it again.
            link.report_fault("watchdog", f"the firmware held the arm: no frame for {status.watchdog_ms} ms")
        asked_at = pending.first_sent if pending is not None else None
        if self._stopped_at is not None and asked_at is not None and asked_at >= self._stopped_at:
            # The first status asked after a stop: the board holds its targets, and they, not the last
            # setpoint written, are the truth (the stop's flush may have discarded setpoints not yet sent).
            link.wire_pulses = list(status.targets)
            self._stopped_at = None
        link.publish_status(status, asked_at)
        if link.status_wanted:
            self.want_status = True  # that one was asked before the caller's request: ask again

    def _report_nak(self, seq: int, nak: protocol.Nak, pending: Outstanding | None) -> None:
        self.link.report_fault("nak", f"board refused frame {seq}: {nak.reason_name}")
        if pending is None or nak.reason not in (protocol.NakReason.TYPE, protocol.NakReason.PAYLOAD):
            return
        name = type(pending.message).__name__
        self.link.emit("fault", kind="refused", detail=f"{name}: {nak.reason_name}")
        self.link.emit("refused", message=name, reason=nak.reason_name,
                       motion=pending.message.TYPE in protocol.MOTION_TYPES)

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
        with self.lock:
            if not (self.decoder.partial and now - self._last_rx >= limit and not self._input_waiting()):
                return
            answers = [self._match(frame, now) for frame in self.decoder.expire()]
            silent = self._end_stall(now, answers)
        self._on_answers(answers, silent)

    def _count_decoder(self) -> None:
        with self.lock:
            now = protocol.DecoderStats(**vars(self.decoder.stats))
        seen = self._seen
        crc = now.crc_errors - seen.crc_errors
        other = (now.dropped - now.crc_errors) - (seen.dropped - seen.crc_errors)  # length, type, size, truncated
        self.stats.noise_bytes += now.noise_bytes - seen.noise_bytes
        self._seen = now
        if crc:
            self.stats.crc_errors += crc
            self.link.report_fault("crc", f"{crc} corrupt frame(s) from the board")
        if other:
            self.stats.decode_errors += other
            self.link.report_fault("decode", f"{other} malformed frame(s) from the board")

    # the link thread: heartbeats and the stall watch

    def _keep_alive(self) -> None:
        """Feed the board's watchdog and watch for a silent board, off the event loop (module docstring)."""
        while not self._keeper_stop.wait(KEEPALIVE_TICK_S):
            if self.lost is not None or self.link.closed:
                return
            try:
                self._check_stall(time.monotonic())
                self._heartbeat(time.monotonic())
            except Exception as exc:  # the port failed under the heartbeat
                self.loop.call_soon_threadsafe(self._on_lost, f"write failed: {exc}")
                return

    def _check_stall(self, now: float) -> None:
        with self.lock:
            if not self._answered or self.stalled is not None or now - self._last_answer < self.link.stall_s:
                return
            waiting = [e for e in self.outstanding.values() if e.stall_at <= now]
            if not waiting:
                return
        if self._input_waiting():
            return  # the answer is in our own input buffer: we are slow, not the board
        oldest = min(waiting, key=lambda e: e.order)
        reason = f"no answer from the board for {(now - oldest.first_sent) * 1000:.0f} ms"
        with self.lock:
            self.stalled = reason
            self._stalled_since = oldest.first_sent
        self.loop.call_soon_threadsafe(self.link.on_stall, reason)

    def _heartbeat(self, now: float) -> None:
        link = self.link
        if link.heartbeats_paused or self.stalled is not None or self._control:
            return
        with self.write_lock:
            with self.lock:
                if now - self._last_write < link.heartbeat_s or len(self.outstanding) >= link.window:
                    return
                if self._motion_outstanding():
                    return  # the awaited motion frame must stay the newest written (module docstring)
            self._write_new(protocol.Heartbeat(), None)

    # sending

    def next_deadline(self, now: float) -> float:
        with self.lock:
            deadlines = [p.deadline for p in self.outstanding.values()]
            partial = self.decoder.partial
        if partial:
            deadlines.append(self._last_rx + self._idle_limit())
        if not self.link.heartbeats_paused:
            deadlines.append(self._last_poll + self.link.status_poll_s)
        return min(deadlines) if deadlines else now + 0.25

    async def step(self, now: float) -> None:
        # Let answers the reader already handed over be reported first (the loop's queue may hold some).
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
        """A motion frame awaits its ACK (superseded ones do not: they are never resent)."""
        with self.lock:
            return any(p.message.TYPE in protocol.MOTION_TYPES and not p.superseded
                       for p in self.outstanding.values())

    def _answer_overdue(self, now: float) -> bool:
        """The board is late: a frame's first ACK deadline passed and nothing at all was answered since it
        was written (superseded frames count: a 50 Hz stream supersedes each frame before its deadline).

        New setpoints wait meanwhile (latest wins in the queue): a board that fell silent is not fed a
        backlog to replay when it wakes, only what was written before its first deadline passed. A single
        lost frame does not pause anything once a later one is answered.
        """
        with self.lock:
            return any(e.answer_by <= now and e.first_sent >= self._last_answer for e in self.outstanding.values())

    @property
    def awaited(self) -> int:
        """Frames whose answer is awaited (superseded frames still in flight are not)."""
        with self.lock:
            return sum(1 for p in self.outstanding.values() if not p.superseded)

    def send_now(self, setpoint: QueuedTargets, cancelled: Callable[[], bool],
                 at: float | None = None) -> float | Literal[False] | None:
        """Write a streamed frame from the calling thread (the streamer's): the time it is done with.

        Registered and written in one critical section like every frame (module docstring), so no other frame
        comes between its registration and its bytes. With ``at`` (a deadline a few ms ahead) and the frame
        writer process running, the writer puts it on the port at ``at`` while this thread holds the write
        lock. False, and nothing written, when ``cancelled()`` (its stream was stopped): checked under the
        write lock, which a stop's write also holds, so the frame is either ahead of the stop on the wire or
        not on it. None (not now, the loop takes it) when the port is lost or the window of unacknowledged
        frames is full. A time also when it was dropped (older than a setpoint already written, or the board
        stalled): nothing is left to do with it.
        """
        link = self.link
        message = setpoint.message
        with self.write_lock:
            if cancelled():
                return False
            with self.lock:
                if self.lost is not None or link.closed or len(self.outstanding) >= link.window:
                    return None
                if self._answer_overdue(time.monotonic()):
                    return None
            try:
                entry = self._write_new(message, setpoint, at, cancelled)
            except FrameDropped:
                return False  # stopped while it waited for its deadline: unregistered, nothing left
            except Exception as exc:
                self.loop.call_soon_threadsafe(self._on_lost, f"write failed: {exc}")
                return None
        done_at = entry.written_at if entry is not None else time.monotonic()
        if entry is not None:
            self.queue.latency_ms.append((done_at - entry.first_sent) * 1000)
            self._note_sent(message)
        link.kick()  # the loop's sender learns the new ACK deadline
        return done_at

    def _next_message(self, now: float) -> tuple[protocol.Message, QueuedTargets | None] | None:
        """Pick what to write next, most important first; None when nothing may go now."""
        link, queue = self.link, self.queue
        urgent = queue.take_urgent()  # stop and limp ignore the window: they must never wait for ACKs
        if urgent is not None:
            return (protocol.Stop() if urgent == STOP else protocol.Limp()), None
        if self.stalled is not None:
            if queue.take_setpoint() is not None:
                self.stats.discarded += 1  # asked during a stall: never sent after it
            return None
        if len(self.outstanding) >= link.window:
            return None
        if len(self.outstanding) >= MIN_IN_FLIGHT and self._in_flight_bytes() * 10 / link.baud >= link.max_in_flight_s:
            return None
        keepalive_ok = not self._motion_outstanding()
        if self._control and keepalive_ok:
            return self._control.popleft(), None
        if queue.setpoint is not None and not self._answer_overdue(now):
            setpoint = queue.take_setpoint()
            assert setpoint is not None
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
        return None

    def _reply_size(self, message: protocol.Message) -> int:
        if isinstance(message, protocol.StatusRequest):
            return protocol.OVERHEAD + protocol.STATUS_PAYLOAD_SIZE
        if isinstance(message, protocol.LimitsRequest):
            return protocol.OVERHEAD + protocol.LIMITS_PAYLOAD_SIZE
        return protocol.OVERHEAD

    def _deadline(self, now: float, message: protocol.Message) -> float:
        with self.lock:
            ahead = sum(len(p.wire) for p in self.outstanding.values())
            replies = sum(self._reply_size(p.message) for p in self.outstanding.values())
            busy = sum(wants_board_time(p.message) for p in self.outstanding.values())  # an EEPROM write ahead
        wire = self.wire_time(ahead + protocol.frame_size(message) + replies + self._reply_size(message))
        return now + self.link.ack_timeout_s + wire + busy + wants_board_time(message)

    def _register(self, message: protocol.Message, now: float, setpoint: QueuedTargets | None) -> Outstanding:
        """Give a frame its SEQ and ACK deadline and count it as the newest written (caller holds both locks)."""
        seq = self.seqs.allocate(self.outstanding)
        wire = protocol.encode(message, seq)
        self._order += 1
        deadline = self._deadline(now, message)
        stall_at = deadline - self.link.ack_timeout_s + self.link.stall_s
        entry = Outstanding(seq, message, wire, now, now, deadline, self._order, stall_at, deadline, setpoint)
        self.outstanding[seq] = entry
        self._sent_seqs[seq] = self._order
        if message.TYPE in protocol.MOTION_TYPES:
            self._newest_motion = self._order
        return entry

    def _write_new(self, message: protocol.Message, setpoint: QueuedTargets | None,
                   at: float | None = None, cancelled: Callable[[], bool] | None = None) -> Outstanding | None:
        """The critical section of a new frame: register and write it as one step; None: not written.

        Runs in the writer thread (frames the loop sends), the streamer's (``send_now``) or the link thread
        (heartbeats), never on the loop. A setpoint older than one already written, or asked while the board
        is stalled, is dropped. Raises when the port fails, or ``FrameDropped`` when a streamed frame was
        cancelled before its deadline (either way the frame is then unregistered).
        """
        with self.write_lock:
            with self.lock:
                if setpoint is not None and not self.queue.may_write(setpoint.stamp):
                    self.stats.coalesced += 1  # a newer setpoint is on the wire already: this one is moot
                    return None
                if self.stalled is not None and message.TYPE not in (protocol.MsgType.STOP, protocol.MsgType.LIMP):
                    self.stats.discarded += 1
                    return None
                if setpoint is not None:  # what a reconnect says again (a streamed frame is recorded only here)
                    self.queue.record(setpoint)
                entry = self._register(message, max(time.monotonic(), at or 0.0), setpoint)
            try:
                self._write_frame(entry, at, cancelled)
            except Exception:
                with self.lock:
                    self.outstanding.pop(entry.seq, None)
                raise
            if setpoint is not None:
                self.queue.wrote(setpoint.stamp)
            self._count_frame(len(entry.wire))
        return entry

    def _write_frame(self, entry: Outstanding, at: float | None = None,
                     cancelled: Callable[[], bool] | None = None) -> None:
        """Put a frame's bytes on the port (caller holds ``write_lock``); a stop or limp goes first (above).

        A streamed frame with its deadline ``at`` goes through the frame writer process when there is one
        (console/link/frame_writer.py), which drops it if ``cancelled()`` or a stop's ``cancel_pending()``
        says so before the deadline; everything else is written here, now.
        """
        if entry.message.TYPE in (protocol.MsgType.STOP, protocol.MsgType.LIMP):
            with contextlib.suppress(Exception):  # a port without an output buffer to flush
                self.port.reset_output_buffer()
        if at is not None and self.writer is not None:
            entry.written_at = self.writer.write_at(entry.wire, at, cancelled or (lambda: False))
            return
        self.port.write(entry.wire)
        entry.written_at = time.monotonic()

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
            self._stopped_at = None
        elif isinstance(message, protocol.Limp):
            link.wire_pulses = [0] * CHANNELS
            self._stopped_at = None
        elif isinstance(message, protocol.Stop):
            self._stopped_at = link.stats.stop_written_at = time.monotonic()
            self.want_status = True  # learn where the arm stopped

    def _input_waiting(self) -> bool:
        """Bytes already in the OS buffer that our reader thread has not picked up yet (a busy machine)."""
        try:
            return bool(self.port.in_waiting)
        except Exception:
            return False
