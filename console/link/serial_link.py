"""The serial link to the arm: pyserial in threads, protocol logic on the asyncio loop.

``ArmLink`` owns one port (anything ``serial.serial_for_url`` opens: ``/dev/ttyUSB0``, a pty, ``socket://``)
and keeps it alive: it opens it, talks to the board, notices when the port vanishes, reopens it with a backoff
and re-sends what the arm should be doing. Blocking serial calls run in two threads (a reader that hands bytes
to the loop with ``call_soon_threadsafe``, and a one-thread writer executor), so the event loop never waits on
the wire.

What the engine sees is three calls and some read-only state:

- ``send_targets(pulses_by_channel, move_ms)``: never blocks, never queues up: the latest setpoint wins;
- ``stop()`` / ``limp()``: jump every queue; a stop also throws away setpoints not yet sent. A stop asked for
  while the port is gone is sent first when it comes back: it is never lost;
- ``state``, ``stats``, ``last_status``, ``current_targets``, ``wire_pulses`` and ``on_event`` callbacks;
- ``stream(source, frame_s, on_frame)``: setpoints sent by a thread of its own (``console/link/streamer.py``)
  on absolute deadlines, each frame written straight to the port from that thread (binary board), so a busy
  event loop cannot delay it: every motion (plans, held jog keys) goes this way. ``send_targets``, ``stop()`` and ``limp()``
  cancel a running stream first; ``stop()`` returns only once no streamed frame is being written, so the
  stop follows every streamed frame on the wire. Frames and their bookkeeping (SEQ, outstanding ACKs, counters)
  are shared between that thread and the loop under ``_Session.lock``; ``_Session.write_lock`` keeps whole
  frames from interleaving on the port.

Two boards are spoken (``board=``):

``binary`` -- the project's PIC firmware (``firmware/PROTOCOL.md``). Every frame is acknowledged.

- Several frames may be unacknowledged at once: at most ``window``, and no more than ``max_in_flight_ms`` of
  wire time (but always ``MIN_IN_FLIGHT``, so the wire does not idle while ACKs travel back). Bounding by
  wire time keeps the queue short at 9600 baud while 115200 still gets a pipe deep enough for full speed.
  Stop and limp ignore these limits.
- The rule that keeps retries from ever reordering motion: a motion frame (targets, stop, limp) whose ACK
  is overdue is resent, with the same SEQ so the board's duplicate check drops it if it had in fact arrived,
  only while it is the newest frame written; if a newer motion frame followed, it is obsolete and dropped.
  Keep-alive frames (heartbeat, status request) are never sent while a motion frame awaits its ACK, which is
  what keeps the awaited frame the newest, and they are not retried themselves (the next is due soon).
- After ``retries`` unanswered resends the link reports DEGRADED, but the frame is not given up: it is resent
  more and more slowly, still with its SEQ, so a stop is never lost and nothing is ever applied twice.
- The ACK deadline is ``ack_timeout_ms`` plus the wire time of the bytes still ahead of the frame and of
  their replies: a fixed 40 ms would count a busy 9600 baud queue as timeouts.

``ssc32`` -- a stock Lynxmotion SSC-32, which never acknowledges. Moves are confirmed by polling: ``Q`` until
it answers "done", then ``QP`` for every channel, compared with the targets to the board's 10 us resolution.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import serial

from console.errors import UserError
from console.link import protocol, ssc32
from console.link.streamer import OnFrame, PlannedSetpoints, SetpointSource, StreamHandle, start_stream

log = logging.getLogger(__name__)

CHANNELS = protocol.CHANNELS
RTT_HISTORY = 60  # samples the link panel draws as a sparkline
RTT_WINDOW = 500  # samples behind p50/p95
DEGRADED_HOLD_S = 1.0  # a fault keeps the link DEGRADED this long after the last one
RECONNECT_MIN_S = 0.1
RECONNECT_MAX_S = 2.0
READ_TIMEOUT_S = 0.05
MIN_IN_FLIGHT = 3  # frames always allowed in flight, whatever the baud rate
RESEND_MAX_S = 1.0  # slowest resend of a frame the board keeps not answering
GRACE_S = 0.005  # an overdue ACK with unread input waiting gets this much longer ...
MAX_GRACE = 4  # ... this many times
RECENT_STREAMS = 256  # streams kept in ArmLink.recent_streams


class LinkState(str, Enum):
    """Where the link stands. The values are what the state and the link panel show."""

    DISCONNECTED = "disconnected"  # no port open (never opened, or it vanished)
    CONNECTING = "connecting"  # port open, the board has not answered yet
    UP = "up"  # the board answers
    DEGRADED = "degraded"  # the board answers, but frames were lost, refused or corrupted recently


@dataclass
class LinkStats:
    """Counters of the wire since the link was created; ``to_dict()`` is what the engine publishes."""

    bytes_out: int = 0
    bytes_in: int = 0
    frames_out: int = 0  # every frame or line written, retries included
    frames_in: int = 0  # every valid frame or reply read
    acks: int = 0
    naks: int = 0
    retries: int = 0
    timeouts: int = 0
    superseded: int = 0  # unacknowledged motion frames made obsolete by a newer one (not resent)
    coalesced: int = 0  # setpoints replaced by a newer one before they were sent (latest wins)
    crc_errors: int = 0
    decode_errors: int = 0  # bad length, unknown type, wrong payload size, malformed SSC-32 replies
    noise_bytes: int = 0
    late_acks: int = 0  # ACKs for frames no longer waited for (already retried, superseded or duplicates)
    reconnects: int = 0
    rtt_last_ms: float | None = None
    rtt_history: deque[float] = field(default_factory=lambda: deque(maxlen=RTT_HISTORY))
    _rtts: deque[float] = field(default_factory=lambda: deque(maxlen=RTT_WINDOW), repr=False)

    def record_rtt(self, ms: float) -> None:
        self.rtt_last_ms = ms
        self.rtt_history.append(ms)
        self._rtts.append(ms)

    def rtt_percentile(self, q: float) -> float | None:
        if not self._rtts:
            return None
        ordered = sorted(self._rtts)
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))]

    @property
    def rtt_p50_ms(self) -> float | None:
        return self.rtt_percentile(0.50)

    @property
    def rtt_p95_ms(self) -> float | None:
        return self.rtt_percentile(0.95)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            name: getattr(self, name)
            for name in (
                "bytes_out", "bytes_in", "frames_out", "frames_in", "acks", "naks", "retries", "timeouts",
                "superseded", "coalesced", "crc_errors", "decode_errors", "noise_bytes", "late_acks",
                "reconnects",
            )
        }
        out["rtt_last_ms"] = _round(self.rtt_last_ms)
        out["rtt_p50_ms"] = _round(self.rtt_p50_ms)
        out["rtt_p95_ms"] = _round(self.rtt_p95_ms)
        out["rtt_history_ms"] = [round(v, 2) for v in self.rtt_history]
        return out


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


@dataclass(frozen=True)
class LinkEvent:
    """What the link tells its listener.

    ``type`` is ``"state"`` (data: state, previous, reason), ``"status"`` (data: status, a
    ``protocol.Status`` or ``Ssc32Status``), ``"confirmed"`` (SSC-32: the move is done; data: pulses) or
    ``"fault"`` (data: kind, detail) for something worth a line in the error log.
    """

    type: str
    data: dict[str, Any]
    t: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class Ssc32Status:
    """What polling a stock SSC-32 tells: the pulses it outputs (to 10 us) and whether a move is running."""

    pulses: tuple[int, ...]
    moving: bool

    def to_json(self) -> dict[str, Any]:
        return {"pulses": list(self.pulses), "moving": self.moving}


def port_error(url: str, exc: BaseException) -> UserError:
    """A sentence naming the port and the likely fix, for an open that failed."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.EACCES or "Permission denied" in text:
        return UserError(
            f"cannot open serial port {url}: permission denied. Add your user to the 'dialout' group "
            "(sudo usermod -aG dialout $USER, then log out and in again), or run with --sim to use the "
            "simulated arm."
        )
    if code == errno.ENOENT or "No such file" in text:
        return UserError(
            f"serial port {url} does not exist. Is the arm plugged in? List the ports with "
            "`armconsole ports`, set [link] port in the config (or --port), or run with --sim."
        )
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or "exclusively lock" in text:
        return UserError(
            f"serial port {url} is busy: another program (a serial terminal, ModemManager) holds it. "
            "Close it and try again."
        )
    return UserError(f"cannot open serial port {url}: {text}. Check the cable and `armconsole ports`, or use --sim.")


@dataclass
class _Outstanding:
    """A binary frame written and not yet acknowledged."""

    seq: int
    message: protocol.Message
    wire: bytes
    first_sent: float
    last_sent: float
    deadline: float
    order: int  # increasing with every write, to know which frame is the newest
    attempts: int = 1
    grace: int = 0  # times the deadline was extended because unread input was waiting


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
        self.status_poll_s = status_poll_ms / 1000
        self.stream_period_s = 1 / stream_hz if stream_hz > 0 else 0.0
        self.window = max(1, window)
        self.max_in_flight_s = max_in_flight_ms / 1000
        self.reconnect_max_s = reconnect_max_s

        self.stats = LinkStats()
        self.state = LinkState.DISCONNECTED
        self.last_status: protocol.Status | Ssc32Status | None = None
        self.version: str | None = None
        self.heartbeats_paused = False  # tests: stop heartbeats and status polls to let the watchdog trip

        # What the arm should do. ``current_targets`` is the latest request (re-sent after a reconnect);
        # ``wire_pulses`` the last targets actually written; both by channel.
        self.current_targets: list[int] | None = None
        self.current_move_ms = 0
        self.wire_pulses: list[int] | None = None
        self._urgent: deque[str] = deque()  # "stop" / "limp", in the order asked
        self._setpoint: tuple[tuple[int, ...], int, float] | None = None  # pulses, move_ms, time asked
        self._last_motion: str | None = None  # "targets" | "stop" | "limp": what to say again on reconnect
        self._next_seq = 1
        self.setpoint_latency_ms: deque[float] = deque(maxlen=RTT_WINDOW)  # asked -> written

        self._wake: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread = 0
        self._close_event: asyncio.Event | None = None
        self._closed = False
        self._run_task: asyncio.Task | None = None
        self._listeners: list[Callable[[LinkEvent], None]] = []
        self._last_fault = -1e9
        self._status_waiters: list[tuple[float, asyncio.Future]] = []  # (asked at, future)
        self._session: _Session | None = None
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
        )
        kwargs.update(overrides)
        return cls(url or section.port, section.baud, section.board, on_event, **kwargs)

    # --- the engine's side ----------------------------------------------------------------------------

    def send_targets(self, pulses_by_channel: Sequence[int], move_ms: int = 0) -> None:
        """Ask for these pulses (us, by channel; 0 = that output off) reached in ``move_ms``. Never blocks.

        A setpoint not yet written is replaced by this one (latest wins), so a slow wire cannot build a
        backlog. The firmware clamps to its channel limits whatever we send; the arm layer clamps first.
        """
        pulses = tuple(int(p) for p in pulses_by_channel)
        protocol.SetTargets(pulses, move_ms)  # validates: 6 channels, u16 values
        self._cancel_stream()  # a direct command overrides a planned motion in progress
        self._queue_setpoint(pulses, move_ms)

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
                              name="armlink-stream")
        self._stream = handle
        self.recent_streams.append(handle)
        return handle

    def _cancel_stream(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.cancel()

    def _stream_send(self, handle: StreamHandle, pulses: tuple[int, ...], move_ms: int) -> None:
        """In the streamer's thread, under the handle's lock (so never after the stream was cancelled)."""
        self.current_targets = list(pulses)
        self.current_move_ms = move_ms
        self._last_motion = "targets"
        session = self._session
        if isinstance(session, _BinarySession) and session.send_now(protocol.SetTargets(pulses, move_ms)):
            return
        if self._loop is not None:  # not writable now: the loop's latest-wins setpoint takes it
            self._loop.call_soon_threadsafe(self._queue_streamed, handle, pulses, move_ms)

    def _queue_streamed(self, handle: StreamHandle, pulses: tuple[int, ...], move_ms: int) -> None:
        if handle.cancelled:
            return  # a stop (or a newer command) came after: this frame must not move the arm
        self._queue_setpoint(pulses, move_ms)

    def _queue_setpoint(self, pulses: tuple[int, ...], move_ms: int) -> None:
        if self._setpoint is not None:
            self.stats.coalesced += 1
        self._setpoint = (pulses, int(move_ms), time.monotonic())
        self.current_targets = list(pulses)
        self.current_move_ms = int(move_ms)
        self._last_motion = "targets"
        self._kick()

    def stop(self) -> None:
        """Hold every servo where it is, before anything else queued; unsent setpoints are dropped."""
        self._cancel_stream()
        self._setpoint = None
        self.current_targets = None
        self._last_motion = "stop"
        if "stop" not in self._urgent:
            self._urgent.append("stop")
        self._kick()

    def limp(self) -> None:
        """Turn every servo output off, before anything else queued."""
        self._cancel_stream()
        self._setpoint = None
        self.current_targets = None
        self._last_motion = "limp"
        if "limp" not in self._urgent:
            self._urgent.append("limp")
        self._kick()

    def subscribe(self, callback: Callable[[LinkEvent], None]) -> None:
        """Another listener besides ``on_event`` (the engine, a benchmark, a test)."""
        self._listeners.append(callback)

    @property
    def up(self) -> bool:
        return self.state in (LinkState.UP, LinkState.DEGRADED)

    @property
    def pending(self) -> bool:
        """Something asked for has not been written yet."""
        return bool(self._urgent) or self._setpoint is not None

    @property
    def in_flight(self) -> int:
        """Frames written and not yet acknowledged (binary board)."""
        return len(self._session.outstanding) if isinstance(self._session, _BinarySession) else 0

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
        self._kick()
        try:
            return await asyncio.wait_for(future, timeout)
        finally:
            if waiter in self._status_waiters:
                self._status_waiters.remove(waiter)

    # --- lifetime -------------------------------------------------------------------------------------

    async def run(self, wait_for_port: bool = False) -> None:
        """Open the port and keep it open until ``close()``.

        If the very first open fails, a ``UserError`` names the port and the fix (unless ``wait_for_port``):
        a typo should stop the console at once. Once the port has worked, losing it only means
        DISCONNECTED and reopening with a backoff up to ``reconnect_max_s``.
        """
        self._loop = asyncio.get_running_loop()
        self._loop_thread = threading.get_ident()
        self._wake = asyncio.Event()
        self._close_event = asyncio.Event()
        self._run_task = asyncio.current_task()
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
            self._set_state(LinkState.DISCONNECTED, "closed")

    async def close(self) -> None:
        """Stop the link; the port is closed and ``run()`` returns."""
        self._cancel_stream()
        self._closed = True
        if self._close_event is not None:
            self._close_event.set()
        self._kick()
        task = self._run_task
        if task is not None and task is not asyncio.current_task():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(task), 2.0)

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
        session_cls = _BinarySession if self.board == "binary" else _Ssc32Session
        session = session_cls(self, port)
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

    # --- shared bookkeeping ---------------------------------------------------------------------------

    def _kick(self) -> None:
        """Wake the sender. Safe from any thread (asyncio.Event itself is not)."""
        if self._wake is None or self._loop is None:
            return
        if threading.get_ident() == self._loop_thread:
            self._wake.set()
        else:
            self._loop.call_soon_threadsafe(self._wake.set)

    def _set_state(self, state: LinkState, reason: str = "") -> None:
        if state == self.state:
            return
        previous, self.state = self.state, state
        log.info("link %s -> %s (%s)", previous.value, state.value, reason)
        self._emit("state", state=state.value, previous=previous.value, reason=reason)

    def _emit(self, type_: str, **data: Any) -> None:
        event = LinkEvent(type_, data)
        for callback in ([self.on_event] if self.on_event else []) + self._listeners:
            try:
                callback(event)
            except Exception:  # a listener's bug must not take the link down
                log.exception("link event listener failed")

    def _fault(self, kind: str, detail: str) -> None:
        self._last_fault = time.monotonic()
        if self.state == LinkState.UP:
            self._set_state(LinkState.DEGRADED, f"{kind}: {detail}")
        self._emit("fault", kind=kind, detail=detail)

    def _answered(self) -> None:
        """The board said something valid: CONNECTING/DEGRADED may become UP."""
        if self.state == LinkState.CONNECTING:
            self._set_state(LinkState.UP, "board answered")
            if time.monotonic() - self._last_fault < DEGRADED_HOLD_S:
                self._set_state(LinkState.DEGRADED, "recent faults")

    def _settle(self) -> None:
        """DEGRADED turns back into UP once no fault happened for DEGRADED_HOLD_S."""
        if self.state == LinkState.DEGRADED and time.monotonic() - self._last_fault >= DEGRADED_HOLD_S:
            self._set_state(LinkState.UP, "no faults for a while")

    def _restate_motion(self) -> None:
        """After (re)connecting, say again what the arm should be doing.

        The board may have restarted (outputs off), its watchdog may have held the arm, or the last command
        may have died with the port. Repeating the last motion command is safe whichever it was: targets
        are idempotent, and a repeated stop or limp only holds or relaxes an arm already told to.
        """
        if self._urgent or self._setpoint is not None:
            return  # something newer is queued: it goes first anyway
        if self._last_motion == "targets" and self.current_targets is not None:
            self._setpoint = (tuple(self.current_targets), self.current_move_ms, time.monotonic())
        elif self._last_motion in ("stop", "limp"):
            self._urgent.append(self._last_motion)

    def _publish_status(self, status: protocol.Status | Ssc32Status, asked_at: float | None) -> None:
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
        self._emit("status", status=status)

    @property
    def status_wanted(self) -> bool:
        """Someone awaits ``request_status()``."""
        return bool(self._status_waiters)


class _Session:
    """One open port: a reader thread, a writer thread, and the board's protocol on the loop."""

    def __init__(self, link: ArmLink, port: serial.SerialBase) -> None:
        self.link = link
        self.port = port
        self.loop = asyncio.get_running_loop()
        self.stats = link.stats
        self.lost: str | None = None
        self.want_status = False
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="armlink-write")
        self._stop_reading = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="armlink-read", daemon=True)
        self._wire_free_at = 0.0  # when the bytes already written will have left at the baud rate
        # The streamer thread writes frames too: ``write_lock`` keeps whole frames from interleaving on the
        # port, ``lock`` guards the bookkeeping both threads change (outstanding frames, SEQ, counters).
        self.write_lock = threading.Lock()
        self.lock = threading.RLock()
        self._reader.start()

    # --- threads --------------------------------------------------------------------------------------

    def _read_loop(self) -> None:
        port = self.port
        while not self._stop_reading.is_set():
            try:
                data = port.read(port.in_waiting or 1)
            except Exception as exc:  # SerialException, OSError, or a port closed under us
                if not self._stop_reading.is_set():
                    self.loop.call_soon_threadsafe(self._on_lost, f"read failed: {exc}")
                return
            if data:
                self.loop.call_soon_threadsafe(self._on_bytes, data)

    def _on_lost(self, reason: str) -> None:
        if self.lost is None:
            self.lost = reason
        self.link._kick()

    def _on_bytes(self, data: bytes) -> None:
        if self.lost is not None:
            return
        self.stats.bytes_in += len(data)
        self.on_bytes(data)
        self.link._kick()

    async def write(self, data: bytes) -> bool:
        """Write in the writer thread; False (and the session ends) when the port is gone."""
        try:
            await self.loop.run_in_executor(self._writer, self._write_all, data)
        except Exception as exc:
            self._on_lost(f"write failed: {exc}")
            return False
        self._count_written(len(data))
        return True

    def _count_written(self, nbytes: int) -> None:
        with self.lock:
            self.stats.bytes_out += nbytes
            now = time.monotonic()
            self._wire_free_at = max(self._wire_free_at, now) + self.wire_time(nbytes)

    def _write_all(self, data: bytes) -> None:
        with self.write_lock:
            self.port.write(data)

    def wire_time(self, nbytes: int) -> float:
        """Seconds ``nbytes`` take on the wire: 10 bits a byte (start, 8 data, stop)."""
        return nbytes * 10 / self.link.baud

    async def shutdown(self) -> None:
        self._stop_reading.set()
        with contextlib.suppress(Exception):
            self.port.cancel_read()
        await self.loop.run_in_executor(None, self._reader.join, 1.0)
        self._writer.shutdown(wait=False)  # a write stuck on a dead port fails once the port is closed
        with contextlib.suppress(Exception):
            self.port.close()

    # --- the protocol loop ----------------------------------------------------------------------------

    async def run(self) -> str:
        """Drive the board until the port is lost or the link closed; returns why."""
        link = self.link
        assert link._wake is not None
        await self.on_connect()
        while self.lost is None and not link._closed:
            now = time.monotonic()
            await self.step(now)
            if self.lost is not None or link._closed:
                break
            link._settle()
            timeout = max(0.0, self.next_deadline(time.monotonic()) - time.monotonic())
            link._wake.clear()
            if self.lost is None and not link._closed:
                timer = self.loop.call_later(min(timeout, 0.25), link._wake.set)
                await link._wake.wait()
                timer.cancel()
        return "closed" if link._closed else (self.lost or "closed")

    async def on_connect(self) -> None: ...

    async def step(self, now: float) -> None: ...

    def next_deadline(self, now: float) -> float:
        return now + 0.25

    def on_bytes(self, data: bytes) -> None: ...


class _BinarySession(_Session):
    """The project's board: framed, acknowledged, CRC-checked (see the module docstring for the rules)."""

    def __init__(self, link: ArmLink, port: serial.SerialBase) -> None:
        super().__init__(link, port)
        self.decoder = protocol.FrameDecoder()
        self._seen = protocol.DecoderStats()
        self.outstanding: dict[int, _Outstanding] = {}
        self._order = 0
        self._newest_motion = -1  # order of the newest motion frame written
        self._control: deque[protocol.Message] = deque()  # watchdog config, queued at connect
        now = time.monotonic()
        self._last_write = now
        self._last_poll = now
        self._last_rx = now

    async def on_connect(self) -> None:
        link = self.link
        self.decoder.reset()
        self._control.append(protocol.WatchdogConfig(link.watchdog_ms))
        self.want_status = True
        link._restate_motion()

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
            self.link._fault("crc", f"{crc} corrupt frame(s) from the board")
        if other:
            self.stats.decode_errors += other
            self.link._fault("decode", f"{other} malformed frame(s) from the board")

    def _on_frame(self, frame: protocol.Frame) -> None:
        message = frame.message
        if isinstance(message, protocol.Nak):
            self.stats.naks += 1
            self.link._answered()
            self._on_nak(frame.seq, message)
            return
        if isinstance(message, (protocol.Ack, protocol.Status)):
            if isinstance(message, protocol.Ack):
                self.stats.acks += 1
            with self.lock:
                pending = self.outstanding.pop(frame.seq, None)
            asked_at = pending.first_sent if pending is not None else None
            self.link._answered()
            if pending is None:
                self.stats.late_acks += 1
            else:
                if pending.attempts == 1:  # Karn: a resent frame's RTT is ambiguous
                    self.stats.record_rtt((time.monotonic() - pending.first_sent) * 1000)
            if isinstance(message, protocol.Status):
                self.link.version = message.version_text
                if message.watchdog_tripped:
                    # Not resumed automatically: the arm holds until the engine (or the user) moves it again.
                    self.link._fault("watchdog", f"the firmware held the arm: no frame for {message.watchdog_ms} ms")
                self.link._publish_status(message, asked_at)
                if self.link.status_wanted:
                    self.want_status = True  # that one was asked before the caller's request: ask again
            return
        self.stats.decode_errors += 1  # a host->board type coming back: a loop-back or a confused board
        self.link._fault("decode", f"unexpected {type(message).__name__} frame from the board")

    def _on_nak(self, seq: int, nak: protocol.Nak) -> None:
        pending = self.outstanding.get(seq) if seq else None
        self.link._fault("nak", f"board refused frame {seq}: {nak.reason_name}")
        if pending is None:
            return  # seq 0: the board could not read the frame; its ack timeout will resend it
        if nak.reason in (protocol.NakReason.CRC, protocol.NakReason.TIMEOUT, protocol.NakReason.LENGTH):
            pending.deadline = 0.0  # treat as timed out now: retried under the usual rules
        else:
            # TYPE / PAYLOAD: the board will never take this frame; resending is pointless.
            with self.lock:
                self.outstanding.pop(seq, None)
            self.link._emit("fault", kind="refused", detail=f"{type(pending.message).__name__}: {nak.reason_name}")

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
            message = self._next_message(time.monotonic())
            if message is None:
                return
            if not await self._send(message):
                return

    def _in_flight_bytes(self) -> int:
        with self.lock:
            return sum(len(p.wire) for p in self.outstanding.values())

    def _motion_outstanding(self) -> bool:
        with self.lock:
            return any(p.message.TYPE in protocol.MOTION_TYPES for p in self.outstanding.values())

    def send_now(self, message: protocol.Message) -> bool:
        """Write a frame from the calling thread (the streamer's), tracked like every other; False: not now.

        The frame is registered (SEQ, ACK deadline, newest motion) and written while holding ``write_lock``, so
        no other frame can come between its registration and its bytes. Refused, leaving it to the loop's
        sender, when the port is lost or the window of unacknowledged frames is full.
        """
        link = self.link
        with self.write_lock:
            with self.lock:
                if self.lost is not None or link._closed or len(self.outstanding) >= link.window:
                    return False
                entry = self._register(message, time.monotonic())
            try:
                self.port.write(entry.wire)
            except Exception as exc:
                with self.lock:
                    self.outstanding.pop(entry.seq, None)
                self.loop.call_soon_threadsafe(self._on_lost, f"write failed: {exc}")
                return False
        self._count_written(len(entry.wire))
        with self.lock:
            self.stats.frames_out += 1
            self._last_write = time.monotonic()
        if isinstance(message, protocol.SetTargets):
            link.setpoint_latency_ms.append((time.monotonic() - entry.first_sent) * 1000)
        self._note_sent(message)
        link._kick()  # the loop's sender learns the new ACK deadline
        return True

    def _next_message(self, now: float) -> protocol.Message | None:
        """Pick what to write next, most important first; None when nothing may go now."""
        link = self.link
        if link._urgent:  # stop and limp ignore the window: they must never wait for ACKs
            kind = link._urgent.popleft()
            return protocol.Stop() if kind == "stop" else protocol.Limp()
        if len(self.outstanding) >= link.window:
            return None
        if len(self.outstanding) >= MIN_IN_FLIGHT and self._in_flight_bytes() * 10 / link.baud >= link.max_in_flight_s:
            return None
        keepalive_ok = not self._motion_outstanding()
        if self._control and keepalive_ok:
            return self._control.popleft()
        if link._setpoint is not None:
            pulses, move_ms, asked = link._setpoint
            link._setpoint = None
            link.setpoint_latency_ms.append((time.monotonic() - asked) * 1000)
            return protocol.SetTargets(pulses, move_ms)
        if not keepalive_ok:
            return None
        if self.want_status or (
            not link.heartbeats_paused and now - self._last_poll >= link.status_poll_s
        ):
            with self.lock:
                asking = any(isinstance(p.message, protocol.StatusRequest) for p in self.outstanding.values())
            if not asking:
                self.want_status = False
                self._last_poll = now
                return protocol.StatusRequest()
        if not link.heartbeats_paused and now - self._last_write >= link.heartbeat_s and not self.outstanding:
            return protocol.Heartbeat()
        return None

    def _allocate_seq(self) -> int:
        """The next SEQ, never 0 (the board's "unknown" in a NAK), kept across reconnects.

        Continuing the count after a reconnect matters: the board drops a frame with the SEQ and TYPE of the
        last one it accepted as a duplicate, and a new session starting again at 1 could repeat exactly that.
        """
        link = self.link
        while True:
            seq = link._next_seq
            link._next_seq = 1 if seq >= 255 else seq + 1
            if seq not in self.outstanding:
                return seq

    def _reply_size(self, message: protocol.Message) -> int:
        if isinstance(message, protocol.StatusRequest):
            return protocol.OVERHEAD + 40
        return protocol.OVERHEAD

    def _deadline(self, now: float, message: protocol.Message) -> float:
        with self.lock:
            ahead = sum(len(p.wire) for p in self.outstanding.values())
            replies = sum(self._reply_size(p.message) for p in self.outstanding.values())
        wire = self.wire_time(ahead + protocol.frame_size(message) + replies + self._reply_size(message))
        return now + self.link.ack_timeout_s + wire

    def _register(self, message: protocol.Message, now: float) -> _Outstanding:
        """Give a frame its SEQ and ACK deadline and count it as the newest written (caller holds ``lock``)."""
        seq = self._allocate_seq()
        wire = protocol.encode(message, seq)
        self._order += 1
        entry = _Outstanding(seq, message, wire, now, now, self._deadline(now, message), self._order)
        self.outstanding[seq] = entry
        if message.TYPE in protocol.MOTION_TYPES:
            self._newest_motion = self._order
        return entry

    async def _send(self, message: protocol.Message) -> bool:
        with self.lock:
            entry = self._register(message, time.monotonic())
        if not await self.write(entry.wire):
            self._requeue(entry)
            return False
        with self.lock:
            self.stats.frames_out += 1
            self._last_write = time.monotonic()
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
                resend = self._on_expired(entry, now)
            if resend and await self.write(entry.wire):
                with self.lock:
                    self.stats.frames_out += 1
                    self._last_write = time.monotonic()

    def _on_expired(self, entry: _Outstanding, now: float) -> bool:
        """Decide the fate of a frame whose ACK is overdue; True means: write it again now."""
        link = self.link
        motion = entry.message.TYPE in protocol.MOTION_TYPES
        newest = entry.order == self._order
        if motion and entry.order < self._newest_motion:
            del self.outstanding[entry.seq]
            self.stats.superseded += 1
            return False
        name = f"{type(entry.message).__name__} {entry.seq}"
        if isinstance(entry.message, (protocol.Heartbeat, protocol.StatusRequest)):
            del self.outstanding[entry.seq]
            link._fault("timeout", f"no answer to {name}")
            return False
        if newest:
            # Same bytes, same SEQ: if the frame did arrive and only its ACK was lost, the board's
            # duplicate check re-ACKs it without applying it twice. Once ``retries`` resends went
            # unanswered the link is degraded, but the frame is not given up (a stop must never be): it is
            # resent more and more slowly, still with its SEQ, until answered or superseded.
            entry.attempts += 1
            entry.last_sent = now
            entry.deadline = self._deadline(now, entry.message)
            self.stats.retries += 1
            beyond = entry.attempts - 1 - link.retries
            if beyond <= 0:
                link._fault("timeout", f"no ACK for {name}: resending")
            else:
                entry.deadline += min(RESEND_MAX_S, link.ack_timeout_s * 2**beyond)
                if beyond == 1:
                    link._fault("lost", f"{name} unacknowledged after {entry.attempts - 1} tries; still resending")
            return True
        # Only a control frame (the watchdog configuration) can be overtaken: it is idempotent, send it afresh.
        del self.outstanding[entry.seq]
        link._fault("timeout", f"no ACK for {name}; newer frames followed, sending it afresh")
        self._requeue(entry)
        return False

    def _requeue(self, entry: _Outstanding) -> None:
        """Put a message that never got through back in the queue, as a fresh frame."""
        link = self.link
        message = entry.message
        if isinstance(message, protocol.Stop) and "stop" not in link._urgent:
            link._urgent.appendleft("stop")
        elif isinstance(message, protocol.Limp) and "limp" not in link._urgent:
            link._urgent.appendleft("limp")
        elif isinstance(message, protocol.SetTargets):
            if link._setpoint is None and link.current_targets == list(message.pulses):
                link._setpoint = (message.pulses, message.move_ms, time.monotonic())
        elif isinstance(message, protocol.WatchdogConfig):
            self._control.append(message)


class _Ssc32Session(_Session):
    """A stock SSC-32: lines out, raw bytes back, nothing acknowledged; moves confirmed by Q / QP polling."""

    def __init__(self, link: ArmLink, port: serial.SerialBase) -> None:
        super().__init__(link, port)
        self.parser = ssc32.ReplyParser()
        # kind, asked at, deadline, and how many moves had been sent then (an answer about an older move
        # must not confirm or refute the newest one)
        self._question: tuple[str, float, float, int] | None = None
        self._moves = 0
        self._confirming = False  # a move was sent and is not confirmed yet
        self._last_poll = 0.0
        self._parser_errors = 0
        self._want_pulses = False
        self._moving = False
        self._moving_asked_at = 0.0
        self._quiet_until = 0.0
        self.channels = list(range(CHANNELS))

    async def on_connect(self) -> None:
        link = self.link
        await self.write(ssc32.cancel())  # drop any half line the board holds from before
        await self._ask("VER", ssc32.query_version())
        link._restate_motion()

    def on_bytes(self, data: bytes) -> None:
        for reply in self.parser.feed(data):
            self.stats.frames_in += 1
            self.link._answered()
            about_move, asked_at = self._moves, time.monotonic()
            if self._question is not None:
                self.stats.record_rtt((time.monotonic() - self._question[1]) * 1000)
                asked_at, about_move = self._question[1], self._question[3]
                self._question = None
            self._on_reply(reply, current=about_move == self._moves, asked_at=asked_at)
        if self.parser.errors != self._parser_errors:
            new = self.parser.errors - self._parser_errors
            self._parser_errors = self.parser.errors
            self.stats.decode_errors += new
            self.link._fault("decode", f"{new} unexpected byte(s) from the SSC-32")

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
            link._publish_status(Ssc32Status(tuple(pulses), reply.moving), None)
        elif isinstance(reply, ssc32.PulsesReply):
            pulses = tuple(reply.pulses.get(ch, 0) for ch in self.channels)
            # As old as the older of its two questions (the moving flag came from the Q before this QP).
            link._publish_status(Ssc32Status(pulses, self._moving), min(asked_at, self._moving_asked_at))
            if link.status_wanted:
                self.want_status = True  # asked before the caller's request: ask Q and QP again
            if self._confirming and current and link.wire_pulses is not None:
                wanted = link.wire_pulses
                if all(w == 0 or abs(w - p) < 10 for w, p in zip(wanted, pulses)):
                    self._confirming = False
                    link._emit("confirmed", pulses=list(pulses))
                else:
                    link._fault("mismatch", f"SSC-32 reports {list(pulses)}, sent {wanted}")
                    self._confirming = False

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
        if self.link._setpoint is not None:  # held back while the wire is busy: wake when it frees
            deadlines.append(self._wire_free_at - self.link.stream_period_s)
        return min(deadlines)

    async def step(self, now: float) -> None:
        link = self.link
        if self._question is not None and now > self._question[2]:
            self.stats.timeouts += 1
            self.parser.reset()
            link._fault("timeout", f"no answer to {self._question[0]}")
            self._question = None
            # Ask nothing for a poll period: a late answer then arrives while no question is pending and
            # is counted as noise, instead of being read as the answer to the next question.
            self._quiet_until = now + link.status_poll_s
        while link._urgent:
            kind = link._urgent.popleft()
            line = ssc32.stop(self.channels) if kind == "stop" else ssc32.limp(self.channels)
            if not await self.write(line * 2):  # twice: unacknowledged, and a damaged line is dropped whole
                link._urgent.appendleft(kind)
                return
            self.stats.frames_out += 1
            if kind == "limp":
                link.wire_pulses = [0] * CHANNELS
            self._confirming = False
        if link._setpoint is not None and self._wire_free_at - time.monotonic() < link.stream_period_s:
            pulses, move_ms, asked = link._setpoint
            link._setpoint = None
            link.setpoint_latency_ms.append((time.monotonic() - asked) * 1000)
            if not await self.write(ssc32.group_move(list(pulses), move_ms or None)):
                link._setpoint = (pulses, move_ms, asked)
                return
            self.stats.frames_out += 1
            link.wire_pulses = list(pulses)
            self._confirming = True
            self._moves += 1
        if self._question is None and time.monotonic() >= self._quiet_until:
            now = time.monotonic()
            if self._want_pulses:
                self._want_pulses = False
                await self._ask("QP", ssc32.query_pulses(self.channels))
            elif self.want_status or now - self._last_poll >= link.status_poll_s:
                self.want_status = False
                self._last_poll = now
                await self._ask("Q", ssc32.query_moving())
