"""The serial link to the arm: ``ArmLink``, the one object the engine talks to.

``ArmLink`` owns one port (anything ``serial.serial_for_url`` opens: ``/dev/ttyUSB0``, a pty, ``socket://``)
and keeps it alive: it opens it, hands it to a session that speaks the board, notices when the port vanishes,
reopens it with a backoff and re-sends what the arm should be doing. The work is split by idea:

- ``console.link.link_types``: ``LinkState``, ``LinkStats``, ``LinkEvent``, ``Ssc32Status``, ``port_error``
  (re-exported here, where callers import them from);
- ``console.link.send_queue``: what waits for the wire (stops first, latest setpoint wins, the order rule for
  setpoints, what to restate after a reconnect);
- ``console.link.session``: one open port, its reader and writer threads and the protocol loop; the boards in
  ``console.link.binary_session`` (framed, acknowledged, retried) and ``console.link.ssc32_session``;
- ``console.link.streamer``: the thread that sends a planned motion on absolute deadlines.

What the engine sees is a few calls and some read-only state:

- ``send_targets(pulses_by_channel, move_ms)``: never blocks, never queues up: the latest setpoint wins;
- ``stop()`` / ``limp()``: jump every queue; a stop also throws away setpoints not yet sent. A stop asked for
  while the port is gone is sent first when it comes back: it is never lost;
- ``state``, ``stats``, ``last_status``, ``current_targets``, ``wire_pulses`` and ``on_event`` callbacks;
- ``stream(source, frame_s, on_frame)``: setpoints sent by a thread of its own (``console/link/streamer.py``)
  on absolute deadlines, each frame written straight to the port from that thread (binary board), so a busy
  event loop cannot delay it: every motion (plans, held jog keys) goes this way. ``send_targets``,
  ``stop()`` and ``limp()`` cancel a running stream first; ``stop()`` returns only once no streamed frame is
  being written, so the stop follows every streamed frame on the wire.

Host writes are ordered (the rule ``tests/test_link_ordering.py`` forces against): registering a frame and
writing its bytes are one critical section under the session's ``write_lock``, whichever thread writes; a
retry checks in that section that it is still the newest frame written; a setpoint asked before the last one
written is dropped there, which is what drops a streamed frame that fell back to the loop after the stream
already wrote a later one. The loop never takes ``write_lock`` (its writes run in the writer thread), so a
stalled port cannot freeze it. Details: ``console.link.binary_session`` and ``console.link.send_queue``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import serial

from console.errors import UserError
from console.link import protocol
from console.link.binary_session import BinarySession, SequenceNumbers
from console.link.board_limits import NoBoardLimits
from console.link.frame_writer import FrameWriter
from console.link.link_types import LinkEvent, LinkState, LinkStats, Ssc32Status, port_error
from console.link.port_lock import PortLock
from console.link.send_queue import QueuedTargets, SendQueue
from console.link.session import Session, WriterHook
from console.link.ssc32_session import Ssc32Session
from console.link.streamer import OnFrame, PlannedSetpoints, SetpointSource, StreamHandle, start_stream

__all__ = ["ArmLink", "LinkEvent", "LinkState", "LinkStats", "Ssc32Status", "port_error"]

log = logging.getLogger(__name__)

CHANNELS = protocol.CHANNELS
DEGRADED_HOLD_S = 1.0  # a fault keeps the link DEGRADED this long after the last one
RECONNECT_MIN_S = 0.1
RECONNECT_MAX_S = 2.0
READ_TIMEOUT_S = 0.05
RECENT_STREAMS = 256  # streams kept in ArmLink.recent_streams
#: The streamer takes each frame this long before its deadline; the frame writer process (or, without one,
#: the streamer thread itself) waits for the deadline. It absorbs the streamer's wait for the GIL: on a quiet
#: host 2-4 ms at p99 behind Textual's renders (docs/engine.md).
WRITE_LEAD_S = 0.010


class ArmLink:
    """One serial link to the arm. Create it, ``await run()`` in a task, talk to it, ``await close()``."""

    def __init__(
        self,
        url: str,
        baud: int = 115200,
        board: str = "binary",
        on_event: Callable[[LinkEvent], None] | None = None,
        *,
        ack_timeout_ms: int = 40,
        retries: int = 3,
        heartbeat_ms: int = 100,
        watchdog_ms: int = 500,
        status_poll_ms: int = 250,
        stream_hz: int = 50,
        window: int = 16,
        max_in_flight_ms: float = 30.0,
        reconnect_max_s: float = RECONNECT_MAX_S,
        slew_us_per_frame: Sequence[int] | None = None,
        stall_ms: float = 0,
    ) -> None:
        if board not in ("binary", "ssc32"):
            raise UserError(f"unknown board {board!r}: use 'binary' (the project's PIC board) or 'ssc32'")
        self.url = url
        self.baud = baud
        self.board = board
        self.on_event = on_event
        self.ack_timeout_s = ack_timeout_ms / 1000
        self.retries = retries
        self.heartbeat_s = heartbeat_ms / 1000
        self.watchdog_ms = watchdog_ms
        # The firmware's own speed ceiling per channel (SLEW_CFG, sent at every connect; None: not sent):
        # no host backlog can then move a servo faster than its limit (firmware/PROTOCOL.md).
        self.slew_us_per_frame = tuple(int(v) for v in slew_us_per_frame) if slew_us_per_frame is not None else None
        self.status_poll_s = status_poll_ms / 1000
        self.stream_period_s = 1 / stream_hz if stream_hz > 0 else 0.0
        # No answer at all for this long, with frames unanswered, is a stall (0: three stream frames plus the
        # ACK timeout; the wire time of what was ahead is added per frame): the motion is stopped.
        self.stall_s = stall_ms / 1000 if stall_ms > 0 else 3 * (self.stream_period_s or 0.02) + self.ack_timeout_s
        self.window = max(1, window)
        self.max_in_flight_s = max_in_flight_ms / 1000
        self.reconnect_max_s = reconnect_max_s

        self.stats = LinkStats()
        self.state = LinkState.DISCONNECTED
        self.last_status: protocol.Status | Ssc32Status | None = None
        self.version: str | None = None
        self.heartbeats_paused = False  # tests: stop heartbeats and status polls to let the watchdog trip
        #: Tests only: runs in the writer thread before each frame the loop writes (``Session.in_writer``).
        self.writer_hook: WriterHook | None = None

        # What the arm should do (``queue``, kept across reconnects) and ``wire_pulses``, the last targets
        # actually written, by channel.
        self.queue = SendQueue(self.stats)
        self.wire_pulses: list[int] | None = None
        self._seqs = SequenceNumbers()

        self.wake: asyncio.Event | None = None  # set to wake the session's loop (``kick``)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread = 0
        self._close_event: asyncio.Event | None = None
        self._closed = False
        self._run_task: asyncio.Task | None = None
        self._listeners: list[Callable[[LinkEvent], None]] = []
        self._last_fault = -1e9
        self._status_waiters: list[tuple[float, asyncio.Future]] = []  # (asked at, future)
        self._session: Session | None = None
        self._stream: StreamHandle | None = None  # the planned motion the streamer thread is sending
        # The latest streams, newest last: their send_times are when each frame was handed to the wire
        # (what benchmarks/engine_benchmark.py measures the setpoint jitter from).
        self.recent_streams: deque[StreamHandle] = deque(maxlen=RECENT_STREAMS)

    @classmethod
    def from_config(cls, section: Any, url: str | None = None, on_event=None, **overrides: Any) -> ArmLink:
        """Build from the config's ``[link]`` section (``console.config.LinkSection``)."""
        kwargs = dict(
            ack_timeout_ms=section.ack_timeout_ms,
            retries=section.retries,
            heartbeat_ms=section.heartbeat_ms,
            watchdog_ms=section.watchdog_ms,
            status_poll_ms=section.status_poll_ms,
            stream_hz=section.stream_hz,
            stall_ms=section.stall_ms,
        )
        kwargs.update(overrides)
        return cls(url or section.port, section.baud, section.board, on_event, **kwargs)

    # --- the engine's side ----------------------------------------------------------------------------

    @property
    def current_targets(self) -> list[int] | None:
        """The latest targets asked for, by channel (re-sent after a reconnect); None after a stop or limp."""
        return self.queue.current_targets

    @property
    def current_move_ms(self) -> int:
        return self.queue.current_move_ms

    @property
    def setpoint_latency_ms(self) -> deque[float]:
        """Asked -> written, per setpoint (ms), the latest ``RTT_WINDOW``."""
        return self.queue.latency_ms

    def send_targets(self, pulses_by_channel: Sequence[int], move_ms: int = 0) -> None:
        """Ask for these pulses (us, by channel; 0 = that output off) reached in ``move_ms``. Never blocks.

        A setpoint not yet written is replaced by this one (latest wins), so a slow wire cannot build a
        backlog. The firmware clamps to its channel limits whatever we send; the arm layer clamps first.
        """
        pulses = tuple(int(p) for p in pulses_by_channel)
        protocol.SetTargets(pulses, move_ms)  # validates: 6 channels, u16 values
        self._cancel_stream()  # a direct command overrides a planned motion in progress
        self.queue.ask_targets(pulses, move_ms)
        self.kick()

    def stream(self, source: SetpointSource, frame_s: float, on_frame: OnFrame | None = None, *,
               start_at: float | None = None) -> StreamHandle:
        """Send a setpoint source from the streamer thread: frame i at ``start_at + source.due(i)``.

        The one way motion reaches the wire (plans, held jog keys, playback; see console/link/streamer.py). On
        the binary board each frame is written in the streamer's thread with its SEQ, tracked and retried like
        any frame (ACKs are handled on the loop), so a busy event loop cannot delay it. When the frame cannot
        be written at once (no session, the window is full, or the SSC-32 board, whose sender paces lines by
        the wire on the loop) it goes to the loop's latest-wins setpoint. A new stream, ``send_targets``,
        ``stop()`` and ``limp()`` cancel the running one first. ``on_frame(SentFrame)`` runs on the loop after
        each frame was handed over. Call on the event loop's thread.
        """
        self._cancel_stream()
        if isinstance(source, PlannedSetpoints) and len(source) and source.pulses.shape[1] != CHANNELS:
            raise ValueError(f"setpoints must have {CHANNELS} channels, got {source.pulses.shape[1]}")
        handle = start_stream(self._stream_send, source, frame_s, start_at=start_at, on_frame=on_frame,
                              name="armlink-stream", lead_s=WRITE_LEAD_S, on_cancel=self._drop_handed_over)
        self._stream = handle
        self.recent_streams.append(handle)
        return handle

    def _drop_handed_over(self) -> None:
        """A cancelled stream's frame that waits in the frame writer for its deadline does not go out."""
        writer = self.frame_writer
        if writer is not None:
            writer.cancel_pending()

    def _cancel_stream(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.cancel()

    def _stream_send(self, handle: StreamHandle, pulses: tuple[int, ...], move_ms: int, at: float) -> float | None:
        """In the streamer's thread, under the handle's lock: the frame on the wire at ``at``, and when it got
        there; None: the stream was cancelled first.

        The handle's lock alone does not keep a frame behind a stop: ``cancel()`` waits for it only briefly,
        and a thread descheduled after its last check would write after the stop. So the write checks
        ``handle.cancelled`` under the port's write lock, which the stop's write takes too. The binary board's
        frame writer process waits for ``at`` itself; without it this thread sleeps until then.
        """
        session = self._session
        writer = session.writer if isinstance(session, BinarySession) else None
        if writer is None:
            handle.sleep_until(at)
        setpoint = self.queue.streamed(pulses, move_ms)  # stamped now: its place in the wire order
        if isinstance(session, BinarySession):
            written = session.send_now(setpoint, cancelled=lambda: handle.cancelled,
                                       at=at if writer is not None else None)
            if written is False:
                return None
            if written is not None:
                return written
        if self._loop is not None:  # not writable now: the loop's latest-wins setpoint takes it
            if session is not None:
                with session.lock:
                    self.stats.stream_fallbacks += 1
            self._loop.call_soon_threadsafe(self._queue_streamed, handle, setpoint)
        return time.monotonic()

    def _queue_streamed(self, handle: StreamHandle, setpoint: QueuedTargets) -> None:
        if handle.cancelled:
            return  # a stop (or a newer command) came after: this frame must not move the arm
        self.queue.fallback(setpoint)  # dropped if the stream already wrote a later frame
        self.kick()

    def stop(self) -> None:
        """Hold every servo where it is, before anything else queued; unsent setpoints are dropped."""
        self._cancel_stream()
        self.queue.ask_stop()
        self.kick()

    def limp(self) -> None:
        """Turn every servo output off, before anything else queued."""
        self._cancel_stream()
        self.queue.ask_limp()
        self.kick()

    def subscribe(self, callback: Callable[[LinkEvent], None]) -> None:
        """Another listener besides ``on_event`` (the engine, a benchmark, a test)."""
        self._listeners.append(callback)

    @property
    def up(self) -> bool:
        return self.state in (LinkState.UP, LinkState.DEGRADED)

    @property
    def pending(self) -> bool:
        """Something asked for has not been written yet (queued, or handed to the writer thread)."""
        return self.queue.pending or (self._session is not None and self._session.handed > 0)

    @property
    def in_flight(self) -> int:
        """Frames written whose answer is awaited (binary board; superseded frames are not awaited)."""
        return self._session.awaited if isinstance(self._session, BinarySession) else 0

    @property
    def frame_writer(self) -> FrameWriter | None:
        """The process that writes streamed frames at their deadlines (binary board on a port with a
        descriptor, while a session runs); None otherwise. Benchmarks and tests read its counters."""
        return self._session.writer if isinstance(self._session, BinarySession) else None

    @property
    def stalled(self) -> bool:
        """The board fell silent with frames unanswered: only stop and limp are written until it answers."""
        return isinstance(self._session, BinarySession) and self._session.stalled is not None

    async def wait_state(self, *states: LinkState, timeout: float = 5.0) -> LinkState:
        """Wait until the link is in one of ``states``; TimeoutError otherwise."""
        deadline = time.monotonic() + timeout
        while self.state not in states:
            if time.monotonic() > deadline:
                raise TimeoutError(f"link still {self.state.value}, wanted {[s.value for s in states]}")
            await asyncio.sleep(0.005)
        return self.state

    async def wait_idle(self, timeout: float = 5.0) -> None:
        """Wait until everything asked for was written and acknowledged."""
        deadline = time.monotonic() + timeout
        while self.pending or self.in_flight:
            if time.monotonic() > deadline:
                raise TimeoutError("link did not drain")
            await asyncio.sleep(0.002)

    async def request_status(self, timeout: float = 2.0) -> protocol.Status | Ssc32Status:
        """Ask the board for a fresh status now (even with heartbeats paused) and return it."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future = loop.create_future()
        waiter = (time.monotonic(), future)
        self._status_waiters.append(waiter)
        if self._session is not None:
            self._session.want_status = True
        self.kick()
        try:
            return await asyncio.wait_for(future, timeout)
        finally:
            if waiter in self._status_waiters:
                self._status_waiters.remove(waiter)

    async def read_limits(self, table: int = protocol.LimitsTable.IN_FORCE, timeout: float = 2.0) -> protocol.Limits:
        """The board's pulse limits in force (or its compiled bounds): ``BinarySession.read_limits``."""
        return await self._limits_session().read_limits(table, timeout)

    async def write_limits(self, windows: Sequence[Sequence[int]], timeout: float = 3.0) -> protocol.Limits:
        """Store new pulse limits in the board's EEPROM once it ACKs: ``BinarySession.write_limits``."""
        return await self._limits_session().write_limits(windows, timeout)

    def _limits_session(self) -> BinarySession:
        session = self._session
        if not isinstance(session, BinarySession):
            raise NoBoardLimits("an SSC-32 board has no stored limits" if self.board == "ssc32"
                                else "the board is not connected")
        return session

    # --- lifetime -------------------------------------------------------------------------------------

    async def run(self, wait_for_port: bool = False) -> None:
        """Open the port and keep it open until ``close()``.

        If the very first open fails, a ``UserError`` names the port and the fix (unless ``wait_for_port``):
        a typo should stop the console at once. Another console owning the port raises ``PortInUse`` (a
        UserError naming its pid and start time) whatever ``wait_for_port`` says. Once the port has worked, losing it only means
        DISCONNECTED and reopening with a backoff up to ``reconnect_max_s``.
        """
        self._loop = asyncio.get_running_loop()
        self._loop_thread = threading.get_ident()
        self.wake = asyncio.Event()
        self._close_event = asyncio.Event()
        self._run_task = asyncio.current_task()
        # One owner per arm (console/link/port_lock.py): held from here to the end of run(), across
        # reconnects; a live owner elsewhere makes this raise PortInUse, naming it, before the port is touched.
        # Taken on the loop on purpose: a local file and a non-blocking flock, and no await between taking it
        # and the try that releases it (a cancellation there would leak it for the life of the process).
        port_lock = PortLock.acquire(self.url)
        backoff = RECONNECT_MIN_S
        opened_once = False
        try:
            while not self._closed:
                try:
                    port = await asyncio.get_running_loop().run_in_executor(None, self._open)
                except (serial.SerialException, OSError, ValueError) as exc:
                    if not opened_once and not wait_for_port:
                        raise port_error(self.url, exc) from None
                    self._set_state(LinkState.DISCONNECTED, f"cannot open {self.url}: {exc}")
                    await self._sleep(backoff)
                    backoff = min(backoff * 2, self.reconnect_max_s)
                    continue
                if opened_once:
                    self.stats.reconnects += 1
                opened_once = True
                backoff = RECONNECT_MIN_S
                reason = await self._run_session(port)
                self._set_state(LinkState.DISCONNECTED, reason)
                if not self._closed:
                    await self._sleep(RECONNECT_MIN_S)
        finally:
            if port_lock is not None:
                port_lock.release()
            self._set_state(LinkState.DISCONNECTED, "closed")

    async def close(self) -> None:
        """Stop the link; the port is closed and ``run()`` returns."""
        self._cancel_stream()
        self._closed = True
        if self._close_event is not None:
            self._close_event.set()
        self.kick()
        task = self._run_task
        if task is not None and task is not asyncio.current_task():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(task), 2.0)

    @property
    def closed(self) -> bool:
        """``close()`` was called: sessions end and nothing more is written."""
        return self._closed

    def _open(self) -> serial.SerialBase:
        # exclusive: a second console (or a serial terminal using flock) on the same port would interleave
        # bytes with ours and corrupt both conversations; better to refuse at open.
        port = serial.serial_for_url(
            self.url, baudrate=self.baud, timeout=READ_TIMEOUT_S, write_timeout=2.0, exclusive=True
        )
        with contextlib.suppress(Exception):
            port.reset_input_buffer()
        return port

    async def _run_session(self, port: serial.SerialBase) -> str:
        session: Session = BinarySession(self, port, self._seqs) if self.board == "binary" else Ssc32Session(self, port)
        self._session = session
        self._set_state(LinkState.CONNECTING, f"opened {self.url}")
        try:
            return await session.run()
        finally:
            self._session = None
            await session.shutdown()

    async def _sleep(self, seconds: float) -> None:
        """Sleep, but wake early on close()."""
        assert self._close_event is not None
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self._close_event.wait(), seconds)

    # --- what the sessions report (console.link.session.LinkOwner) -------------------------------------

    def kick(self) -> None:
        """Wake the sender. Safe from any thread (asyncio.Event itself is not)."""
        if self.wake is None or self._loop is None:
            return
        if threading.get_ident() == self._loop_thread:
            self.wake.set()
        else:
            self._loop.call_soon_threadsafe(self.wake.set)

    def _set_state(self, state: LinkState, reason: str = "") -> None:
        if state == self.state:
            return
        previous, self.state = self.state, state
        log.info("link %s -> %s (%s)", previous.value, state.value, reason)
        self.emit("state", state=state.value, previous=previous.value, reason=reason)

    def emit(self, type_: str, **data: Any) -> None:
        """Tell every listener (on the loop)."""
        event = LinkEvent(type_, data)
        for callback in ([self.on_event] if self.on_event else []) + self._listeners:
            try:
                callback(event)
            except Exception:  # a listener's bug must not take the link down
                log.exception("link event listener failed")

    def report_fault(self, kind: str, detail: str, degrade: bool = True) -> None:
        """Something went wrong on the wire: a ``fault`` event, and (``degrade``) DEGRADED for ``DEGRADED_HOLD_S``."""
        if degrade:
            self._last_fault = time.monotonic()
            if self.state == LinkState.UP:
                self._set_state(LinkState.DEGRADED, f"{kind}: {detail}")
        self.emit("fault", kind=kind, detail=detail)

    def on_stall(self, reason: str) -> None:
        """The board fell silent (the session's link thread saw it): stop the motion, say so.

        The stream is cancelled and a STOP goes ahead of everything (it flushes what the OS still holds), so
        the STOP is the first frame the board sees when it wakes; nothing else is written until it answers.
        """
        self.stats.stalls += 1
        self.stop()
        self.report_fault("stall", f"{reason}: streaming stopped, the arm is told to hold")
        self.emit("stall", reason=reason)

    def on_resume(self, silent_s: float) -> None:
        """The stalled board answers again: ask where it holds, so the next motion starts from there."""
        if self._session is not None:
            self._session.want_status = True
        self.report_fault("resumed", f"the board answers again after {silent_s * 1000:.0f} ms of silence")
        self.emit("resumed", silent_ms=round(silent_s * 1000))

    def board_answered(self) -> None:
        """The board said something valid: CONNECTING/DEGRADED may become UP."""
        if self.state == LinkState.CONNECTING:
            self._set_state(LinkState.UP, "board answered")
            if time.monotonic() - self._last_fault < DEGRADED_HOLD_S:
                self._set_state(LinkState.DEGRADED, "recent faults")

    def settle_state(self) -> None:
        """DEGRADED turns back into UP once no fault happened for DEGRADED_HOLD_S."""
        if self.state == LinkState.DEGRADED and time.monotonic() - self._last_fault >= DEGRADED_HOLD_S:
            self._set_state(LinkState.UP, "no faults for a while")

    def publish_status(self, status: protocol.Status | Ssc32Status, asked_at: float | None) -> None:
        """Record and announce a status.

        ``asked_at`` is when the question it answers was written (None: a partial status, like an SSC-32 ``Q``
        answer before its ``QP``). It answers only the ``request_status()`` calls made before that question:
        a reply to a poll that was already on its way describes the arm before the caller's last command.
        """
        self.last_status = status
        if asked_at is not None:
            for waiter in [w for w in self._status_waiters if w[0] <= asked_at]:
                self._status_waiters.remove(waiter)
                if not waiter[1].done():
                    waiter[1].set_result(status)
        self.emit("status", status=status)

    @property
    def status_wanted(self) -> bool:
        """Someone awaits ``request_status()``."""
        return bool(self._status_waiters)
