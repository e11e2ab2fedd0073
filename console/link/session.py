"""One open serial port: the reader thread, the writer thread, and the loop that drives a board's protocol.

Blocking serial calls never run on the event loop, which also renders the TUI and must not wait on a wire
that may stall (a USB adapter that stops draining blocks ``write`` for up to its write timeout):

- a **reader thread** blocks in ``port.read`` and hands whatever arrives to ``received`` (in that thread);
  the SSC-32 session passes the bytes to the loop, the binary session matches ACKs right there (so a busy
  loop cannot make a live board look silent) and passes the answers on;
- a **one-thread writer executor** does the loop's writes, so writes leave in the order they were asked and
  the loop only awaits them. ``write_lock`` is held around every write to the port, from whichever thread
  (the writer, or the streamer thread of ``console.link.streamer``), so whole frames never interleave; the
  loop itself never takes it. ``lock`` guards the bookkeeping shared between threads (counters, the binary
  board's outstanding frames) and is only ever held briefly, never around I/O, so the loop can always take
  it. Lock order, everywhere: ``write_lock`` before ``lock``.

A session lives as long as its port; ``ArmLink`` starts a new one after a reconnect. Subclasses speak a board:
``console.link.binary_session`` (the project's framed, acknowledged protocol) and
``console.link.ssc32_session`` (a stock SSC-32).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol, TypeVar

import serial

from console.link import protocol
from console.link.link_types import LinkStats, Ssc32Status
from console.link.send_queue import SendQueue

T = TypeVar("T")

#: ``hook(kind, message)``: tests only; see ``Session.in_writer``.
WriterHook = Callable[[str, protocol.Message], None]


class LinkOwner(Protocol):
    """What a session needs from the ``ArmLink`` that opened its port (settings, the queue, reporting)."""

    baud: int
    ack_timeout_s: float
    retries: int
    heartbeat_s: float
    watchdog_ms: int
    status_poll_s: float
    stream_period_s: float
    window: int
    max_in_flight_s: float
    heartbeats_paused: bool
    stall_s: float
    stats: LinkStats
    queue: SendQueue
    wire_pulses: list[int] | None
    version: str | None
    last_status: protocol.Status | Ssc32Status | None
    writer_hook: WriterHook | None
    wake: asyncio.Event | None

    @property
    def closed(self) -> bool: ...
    @property
    def status_wanted(self) -> bool: ...
    def kick(self) -> None: ...
    def report_fault(self, kind: str, detail: str, degrade: bool = True) -> None: ...
    def on_stall(self, reason: str) -> None: ...
    def on_resume(self, silent_s: float) -> None: ...
    def board_answered(self) -> None: ...
    def settle_state(self) -> None: ...
    def emit(self, type_: str, **data: Any) -> None: ...
    def publish_status(self, status: protocol.Status | Ssc32Status, asked_at: float | None) -> None: ...


class Session:
    """One open port: a reader thread, a writer thread, and the board's protocol on the loop."""

    def __init__(self, link: LinkOwner, port: serial.SerialBase) -> None:
        self.link = link
        self.port = port
        self.loop = asyncio.get_running_loop()
        self.stats = link.stats
        self.queue = link.queue
        self.lost: str | None = None
        self.want_status = False
        self.handed = 0  # frames handed to the writer thread and not written (or dropped) yet
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="armlink-write")
        self._stop_reading = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="armlink-read", daemon=True)
        self._wire_free_at = 0.0  # when the bytes already written will have left at the baud rate
        self.write_lock = threading.RLock()  # held around every port write (see the module docstring)
        self.lock = threading.RLock()  # the shared bookkeeping; never held around I/O

    def start_threads(self) -> None:
        """Start reading (``run`` calls it, once the subclass is fully built)."""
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
                self.received(data)

    def received(self, data: bytes) -> None:
        """Bytes from the port, in the reader thread: by default the loop takes them (``on_bytes``)."""
        self.loop.call_soon_threadsafe(self._on_bytes, data)

    def _on_lost(self, reason: str) -> None:
        if self.lost is None:
            self.lost = reason
        self.link.kick()

    def _on_bytes(self, data: bytes) -> None:
        if self.lost is not None:
            return
        self.stats.bytes_in += len(data)
        self.on_bytes(data)
        self.link.kick()

    async def write(self, data: bytes) -> bool:
        """Write in the writer thread; False (and the session ends) when the port is gone."""
        try:
            await self.loop.run_in_executor(self._writer, self._write_all, data)
        except Exception as exc:
            self._on_lost(f"write failed: {exc}")
            return False
        self.count_written(len(data))
        return True

    async def in_writer(self, kind: str, message: protocol.Message, job: Callable[..., T], *args: Any) -> T:
        """Run ``job(*args)`` in the writer thread, after the loop's earlier writes; its exceptions propagate.

        The binary session runs each frame's critical section (decide, register, write) this way, so a
        stalled port blocks the writer thread and never the loop. ``link.writer_hook(kind, message)``, when a
        test sets it, runs first, in the writer thread, before the job takes ``write_lock``: the one moment
        another thread's frame may pass this one, which the ordering tests widen on purpose.
        """
        self.handed += 1
        try:
            return await self.loop.run_in_executor(self._writer, self._hooked, kind, message, job, args)
        finally:
            self.handed -= 1

    def _hooked(self, kind: str, message: protocol.Message, job: Callable[..., T], args: tuple[Any, ...]) -> T:
        hook = self.link.writer_hook
        if hook is not None:
            hook(kind, message)
        return job(*args)

    def count_written(self, nbytes: int) -> None:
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
        if self._reader.ident is not None:
            await self.loop.run_in_executor(None, self._reader.join, 1.0)
        self._writer.shutdown(wait=False)  # a write stuck on a dead port fails once the port is closed
        with contextlib.suppress(Exception):
            self.port.close()

    # --- the protocol loop ----------------------------------------------------------------------------

    async def run(self) -> str:
        """Drive the board until the port is lost or the link closed; returns why."""
        link = self.link
        assert link.wake is not None
        self.start_threads()
        await self.on_connect()
        while self.lost is None and not link.closed:
            now = time.monotonic()
            await self.step(now)
            if self.lost is not None or link.closed:
                break
            link.settle_state()
            timeout = max(0.0, self.next_deadline(time.monotonic()) - time.monotonic())
            link.wake.clear()
            if self.lost is None and not link.closed:
                timer = self.loop.call_later(min(timeout, 0.25), link.wake.set)
                await link.wake.wait()
                timer.cancel()
        return "closed" if link.closed else (self.lost or "closed")

    async def on_connect(self) -> None: ...

    async def step(self, now: float) -> None: ...

    def next_deadline(self, now: float) -> float:
        return now + 0.25

    def on_bytes(self, data: bytes) -> None: ...
