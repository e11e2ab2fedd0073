"""The frame writer process (console/link/frame_writer.py): bytes reach the descriptor at their deadline, in
order, and a writer that is gone is an error, never a frame silently lost. The port here is a pipe (what
matters is the descriptor the process inherits); streaming through it to the real firmware is in
tests/test_link_streamer.py."""

from __future__ import annotations

import fcntl
import os
import re
import threading
import time
from pathlib import Path

import pytest

from console.link.frame_writer import CANCEL, REQUEST, FrameDropped, FrameWriter, WriterGone, start_frame_writer
from console.priority import RT_SPIN_LIMIT_US, STREAMER_NICE, WRITER_RT_PRIORITY
from tests.test_priority import realtime_possible
from tests.helpers import wait_until


@pytest.fixture
def pipe():
    read_end, write_end = os.pipe()
    yield read_end, write_end
    for fd in (read_end, write_end):
        try:
            os.close(fd)
        except OSError:
            pass


def test_frames_leave_at_their_deadline_in_order(pipe):
    read_end, write_end = pipe
    writer = FrameWriter(write_end)
    try:
        asked = time.monotonic()
        deadlines = [asked + 0.03 + 0.02 * i for i in range(3)]
        written = [writer.write_at(bytes([0xA5, i]) * 4, at) for i, at in enumerate(deadlines)]
        assert os.read(read_end, 64) == b"".join(bytes([0xA5, i]) * 4 for i in range(3))
        assert all(w >= at for w, at in zip(written, deadlines))  # never before its deadline (one clock)
        late = writer.write_at(b"now", asked)  # a deadline already past: written at once
        assert late >= written[-1] and os.read(read_end, 8) == b"now"
        assert writer.writes == 4
    finally:
        writer.close()
    assert not writer.alive


def test_a_full_port_is_waited_for_not_dropped(pipe):
    """pyserial opens a port non-blocking: a write into a full buffer must wait for it to drain."""
    read_end, write_end = pipe
    fcntl.fcntl(write_end, fcntl.F_SETFL, fcntl.fcntl(write_end, fcntl.F_GETFL) | os.O_NONBLOCK)
    filled = 0
    try:
        while True:
            filled += os.write(write_end, b"x" * 4096)
    except BlockingIOError:
        pass
    writer = FrameWriter(write_end)
    try:
        result: list[float] = []
        thread = threading.Thread(target=lambda: result.append(writer.write_at(b"frame", time.monotonic())))
        thread.start()
        drained = b""
        while not drained.endswith(b"frame"):
            drained += os.read(read_end, 65536)
        thread.join(10)
        assert result and len(drained) == filled + len(b"frame")
    finally:
        writer.close()


def test_a_writer_that_died_is_an_error(pipe):
    _, write_end = pipe
    writer = FrameWriter(write_end)
    writer._proc.kill()
    writer._proc.wait()
    with pytest.raises(WriterGone):
        writer.write_at(b"frame", time.monotonic())
    writer.close()


def test_ports_without_a_descriptor_have_no_writer():
    class SocketLike:
        def fileno(self) -> int:
            raise OSError("no fileno on a socket:// port")

    assert start_frame_writer(SocketLike()) is None
    assert start_frame_writer(object()) is None


def test_a_cancelled_frame_is_dropped_before_its_deadline(pipe):
    read_end, write_end = pipe
    os.set_blocking(read_end, False)
    writer = FrameWriter(write_end)
    try:
        outcome: list[object] = []

        def hand_over() -> None:
            try:
                outcome.append(writer.write_at(b"late", time.monotonic() + 30.0))
            except FrameDropped as dropped:
                outcome.append(dropped)

        thread = threading.Thread(target=hand_over)
        thread.start()
        wait_until(lambda: writer._pending, 10, "the frame handed over")
        writer.cancel_pending()  # a stop: from another thread, long before the deadline
        thread.join(10)
        assert outcome and isinstance(outcome[0], FrameDropped) and writer.dropped == 1
        with pytest.raises(BlockingIOError):
            os.read(read_end, 16)  # nothing of it reached the port
        # a cancel that came while the frame was being handed over: write_at asks cancelled() once it is
        with pytest.raises(FrameDropped):
            writer.write_at(b"also", time.monotonic() + 30.0, cancelled=lambda: True)
        # a cancel for a frame already gone never drops a later one
        os.write(writer._cancel, CANCEL.pack(1))
        assert writer.write_at(b"next", time.monotonic()) > 0
        wait_until(lambda: _readable(read_end), 10, "the next frame on the port")
        assert os.read(read_end, 16) == b"next" and writer.writes == 1
    finally:
        writer.close()


def _readable(fd: int) -> bool:
    import select

    return bool(select.select([fd], [], [], 0)[0])


def test_a_writer_whose_console_stopped_listening_exits_quietly(pipe, capfd):
    """The console gave up on a frame and closed its end of the answers (a port that did not drain within the
    answer's grace, then the session closed the writer): the writer still puts the frame on the port, finds
    nobody to answer and must end without a traceback, which would land in the operator's terminal. Seen in a
    loaded run of the acceptance tests. The request goes in by hand: no console thread is left waiting."""
    read_end, write_end = pipe
    writer = FrameWriter(write_end)
    os.write(writer._to, REQUEST.pack(1, time.monotonic() + 0.2, 5) + b"frame")
    os.close(writer._from)
    assert writer._proc.wait(timeout=5) == 0
    assert os.read(read_end, 16) == b"frame"  # written at its deadline all the same
    assert "Traceback" not in capfd.readouterr().err


def scheduling_of(pid: int) -> tuple[int, int]:
    """The policy (field 41) and nice value (field 19) of /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[38]), int(fields[16])


def test_the_writer_runs_real_time_where_permitted_and_bounded_by_a_spin_limit(pipe):
    """SCHED_FIFO where the kernel allows it (root in CI), else the streamer's nice value, else normal; in every
    case under RLIMIT_RTTIME, so a writer that ever spun would be ended by the kernel, not starve the host."""
    _, write_end = pipe
    may_be_realtime = realtime_possible()
    writer = FrameWriter(write_end)
    try:
        writer.write_at(b"x", time.monotonic())  # the writer works at the scheduling it was given
        policy, nice = scheduling_of(writer.pid)
        if may_be_realtime:
            assert policy == os.SCHED_FIFO and os.sched_getparam(writer.pid).sched_priority == WRITER_RT_PRIORITY
            assert writer.scheduling == "real-time"
        else:
            assert policy == os.SCHED_OTHER and nice in (STREAMER_NICE, os.getpriority(os.PRIO_PROCESS, 0))
            assert writer.scheduling == ("niced" if nice == STREAMER_NICE else "normal")
        limits = Path(f"/proc/{writer.pid}/limits").read_text()
        assert re.search(rf"Max realtime timeout\s+{RT_SPIN_LIMIT_US}\s+{RT_SPIN_LIMIT_US}\s+us", limits)
    finally:
        writer.close()
