"""A process of its own that puts streamed frames on the port at their deadline: a writer with no GIL to wait for.

Why a process: the streamer thread (console/link/streamer.py) shares the console's interpreter lock with
Textual's renders and with C calls that do not give it up at the switch interval. On a quiet host whose bare
floor is 0.14-0.35 ms (p99), the thread's writes were 2.0-3.9 ms off their deadlines (docs/engine.md): the
tail is the console's own process. This writer is a tiny interpreter that only sleeps and writes, so its
lateness is the host's floor. Where the kernel permits it (root, or an RLIMIT_RTPRIO), the writer runs
SCHED_FIFO, so that floor is a real-time task's, not a nice one's (console/priority.py says why and how it is
kept from ever starving the machine).

How it is used: the streamer wakes ``lead_s`` before a frame's deadline, the session registers the frame (SEQ,
ACK deadline) under its write lock as always, and ``write_at`` hands the encoded bytes with their deadline to
this process and waits (the GIL released) until it reports the time it wrote them. The session holds its write
lock for that wait, so the wire order is still the order in which frames were registered, and a stop written
after it follows the frame on the wire. The port stays the console's: the writer holds a copy of its file
descriptor, inherited at start; the console's own writes (stops, heartbeats, status polls) still go through
pyserial, never at the same time as the writer's (the write lock).

A stop must not wait behind a frame that is only waiting for its deadline: ``cancel(frame)`` (any thread) tells
the writer, on a pipe of its own, to drop that frame if it has not written it yet. ``write_at`` then raises
``FrameDropped`` and the session unregisters the frame, so the stop goes out at once and no ACK is awaited for
a frame that never left. Each frame has an id, so a cancel that arrives too late never drops a later frame.

The messages on the writer's stdin are ``<Q d I`` (frame id, deadline as ``time.monotonic()``, length) and the
bytes; on the cancel pipe ``<Q`` (a frame id); on its stdout it answers ``<d B``: the time the last byte was
handed to the OS and WRITTEN, or DROPPED, or FAILED with the errno in place of the time. Both processes read
the same clock (CLOCK_MONOTONIC is system-wide on Linux).
"""

from __future__ import annotations

import logging
import os
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable

from console import priority

log = logging.getLogger(__name__)

REQUEST = struct.Struct("<QdI")
CANCEL = struct.Struct("<Q")
REPLY = struct.Struct("<dB")
WRITTEN, DROPPED, FAILED = 0, 1, 2
#: How long ``write_at`` waits past a frame's deadline for the writer's answer: the port's write timeout.
ANSWER_GRACE_S = 2.0


class FrameDropped(Exception):
    """The frame was cancelled before its deadline: nothing of it reached the port."""


class WriterGone(OSError):
    """The writer process does not answer (it died, or the pipe broke): the frame may not have been written."""


class FrameWriter:
    """The console's handle on the writer process of one open port."""

    def __init__(self, fd: int) -> None:
        cancel_read, self._cancel = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", "-c", _CHILD, str(fd), str(cancel_read)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(fd, cancel_read), close_fds=True,
            )
        finally:
            os.close(cancel_read)
        # real-time where permitted, else niced (console/priority.py says why this one process, and no thread)
        self.scheduling = priority.schedule_for_deadlines(self._proc.pid)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._to, self._from = self._proc.stdin.fileno(), self._proc.stdout.fileno()
        self._lock = threading.Lock()  # one frame at a time (the session's write lock already ensures it)
        self._pending_lock = threading.Lock()
        self._pending = 0  # id of the frame handed over and not answered yet (0: none)
        self._ids = 0
        self.writes = 0
        self.dropped = 0

    @property
    def pid(self) -> int:
        """The writer's process id (to read its scheduling from /proc, or find it in ``ps``)."""
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def write_at(self, data: bytes, at: float, cancelled: Callable[[], bool] = lambda: False) -> float:
        """Write ``data`` to the port at ``at`` (``time.monotonic()``), at once if that has passed; the time it
        was written. Blocks until then, without holding the GIL.

        Raises ``FrameDropped`` when ``cancel_pending()`` came first, or ``cancelled()`` is true once the frame
        is handed over (a cancel that came while it was being handed over), ``WriterGone`` or ``OSError``.
        """
        with self._lock:
            self._ids += 1
            frame = self._ids
            try:
                with self._pending_lock:
                    self._pending = frame
                _write_all(self._to, REQUEST.pack(frame, at, len(data)) + data)
                if cancelled():
                    self.cancel_pending()
                reply = _read_exactly(self._from, REPLY.size, at + ANSWER_GRACE_S)
            except OSError as err:
                raise WriterGone(f"the frame writer process is gone: {err}") from err
            finally:
                with self._pending_lock:
                    self._pending = 0
        value, outcome = REPLY.unpack(reply)
        if outcome == DROPPED:
            self.dropped += 1
            raise FrameDropped("cancelled before its deadline")
        if outcome == FAILED:
            raise OSError(int(value), os.strerror(int(value)))
        self.writes += 1
        return value

    def cancel_pending(self) -> None:
        """Drop the frame handed over, if it has not been written yet (any thread; returns at once)."""
        with self._pending_lock:
            if self._pending:
                try:
                    os.write(self._cancel, CANCEL.pack(self._pending))
                except OSError:
                    pass  # the writer is gone: write_at says so

    def close(self) -> None:
        """End the process (its stdin closes: it exits); it holds nothing the console needs."""
        try:
            os.close(self._cancel)
        except OSError:
            pass
        for stream in (self._proc.stdin, self._proc.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        try:
            self._proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


def start_frame_writer(port: object) -> FrameWriter | None:
    """The writer for an open pyserial port, or None where there is no descriptor to share (``socket://``,
    ``loop://``) or no process can be started: streamed frames are then written by the streamer thread."""
    try:
        fd = port.fileno()  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 - pyserial's URL ports raise various errors here
        return None
    if not isinstance(fd, int) or fd < 0:
        return None
    try:
        return FrameWriter(fd)
    except OSError as err:
        log.warning("no frame writer process (%s): streamed frames are written by the streamer thread", err)
        return None


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_exactly(fd: int, size: int, give_up_at: float) -> bytes:
    import select

    data = b""
    while len(data) < size:
        left = give_up_at - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise OSError("no answer in time")
        chunk = os.read(fd, size - len(data))
        if not chunk:
            raise OSError("the pipe closed")
        data += chunk
    return data


#: The writer itself, run by ``python -I -S -c`` so it imports nothing but what it uses (starts in ~20 ms).
_CHILD = r"""
import os, select, struct, sys, time
fd, cancels = int(sys.argv[1]), int(sys.argv[2])  # its scheduling is set by the console
REQUEST, CANCEL, REPLY = struct.Struct("<QdI"), struct.Struct("<Q"), struct.Struct("<dB")
WRITTEN, DROPPED, FAILED = 0, 1, 2
inp, out = sys.stdin.buffer.raw, sys.stdout.buffer.raw
def answer(value, outcome):
    try:
        out.write(REPLY.pack(value, outcome))
    except BrokenPipeError:
        sys.exit(0)  # the console closed our pipes (it gave up on this frame, or shut down): we are done
def read(n):
    data = b""
    while len(data) < n:
        chunk = inp.read(n - len(data))
        if not chunk:
            sys.exit(0)
        data += chunk
    return data
def cancelled(frame):
    ids = os.read(cancels, 4096)
    return any(CANCEL.unpack_from(ids, i)[0] == frame for i in range(0, len(ids) - 7, CANCEL.size))
def wait(frame, at):
    while True:
        left = at - time.monotonic()
        ready = select.select([cancels], [], [], max(0.0, left))[0]
        if ready and cancelled(frame):
            return False
        if left <= 0 or not ready and time.monotonic() >= at:
            return True
while True:
    frame, at, size = REQUEST.unpack(read(REQUEST.size))
    data = memoryview(read(size))
    if not wait(frame, at):
        answer(0.0, DROPPED)
        continue
    try:
        while data:
            try:
                data = data[os.write(fd, data):]
            except BlockingIOError:  # pyserial opens the port non-blocking: wait until it drains
                select.select([], [fd], [], 1.0)
        answer(time.monotonic(), WRITTEN)
    except OSError as err:
        answer(float(err.errno or 5), FAILED)
"""
