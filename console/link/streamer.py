"""The one scheduler for every setpoint stream: a thread that sends setpoints on absolute monotonic deadlines.

Why a thread: the console's asyncio loop also renders the TUI, and Textual's slowest renders take longer than a
20 ms servo frame. A setpoint timed by the loop waits for the render to finish (measured: jitter p99 11-22 ms
with the TUI up, 7.2 ms for a held jog key). This thread sleeps until frame i's deadline
(``start_at + source.due(i)``) less a lead (``lead_s``), asks the source for the frame *then*, and hands it to
the wire through the ``send`` callable its owner gives it, which puts it there at the deadline. ``ArmLink``
registers the frame in this thread and gives its bytes to a writer process of their own that waits for the
deadline (console/link/frame_writer.py): this thread's wait for the GIL (2-4 ms at p99 behind Textual's renders
on a quiet host) then falls inside the lead instead of on the wire.

What is streamed is a ``SetpointSource``: a planned motion's precomputed pass (``PlannedSetpoints``) or a live
source that computes each frame when it is due (a held jog key's tracker: ``console.execution``). Plans,
hold-to-jog, fingertip jog and sequence playback all go through here: one schedule, one lateness rule.

Rules it keeps:

- Absolute deadlines, so scheduling error never accumulates into a slower motion. A frame more than
  ``LATE_SHIFT_FRAMES`` late (the machine stalled) shifts the rest of the schedule instead of catching up,
  which would bunch setpoints into one servo frame and break the speed limit (``late_frames`` counts them).
- ``cancel()`` is final: each frame is sent under the handle's lock after checking the cancel flag, and
  ``cancel()`` waits (briefly) for a send in progress, so once it returns no frame of this stream is being or
  will be sent. The wait is bounded, so the ``send`` callable checks ``handle.cancelled`` once more where the
  wire's order is decided (``ArmLink`` does, under the port's write lock, and says False: not written). This
  is what lets ``ArmLink.stop()`` promise that its stop frame follows every streamed frame on the wire, even
  when the streamer thread was descheduled between its check and its write. A frame already handed to the
  frame writer and waiting for its deadline is dropped (``on_cancel``), so a stop never waits the lead out.
- The loop hears about frames afterwards (``on_frame(SentFrame)`` via ``call_soon_threadsafe``, with the
  joints, the pulses and the time each was written): reporting may lag when the loop is busy, sending does
  not. A report that reaches the loop after its stream was cancelled says so (``stream_cancelled``): by then
  a stop may have read the board back, and the board's answer is newer than the report.
- While a stream runs, the interpreter's GIL switch interval is lowered (``SWITCH_INTERVAL_S``): a waking
  thread otherwise waits up to 5 ms for a busy loop thread to let go of the GIL, which alone would spend the
  3 ms jitter budget (measured here with a busy loop thread: lateness p50 5.3 ms at the default 5 ms, 0.4 ms
  at 0.1 ms). It is restored when the last stream ends.
- Python's cyclic garbage collector stops every thread while it runs, and a full collection in the running
  console takes tens of milliseconds (measured in the TUI benchmark: 22, 38 and 63 ms). While a stream runs,
  automatic collection is switched off and the streamer thread runs the young-generation collections
  itself, right after sending a frame, when the next deadline is a frame away; full collections wait until
  the stream ends (a motion lasts seconds; reference counting still frees everything not in a cycle).
- The thread asks the kernel for a higher priority (``console.priority``, this thread only) so that on a
  loaded machine it is scheduled soon after its timer fires. That needs CAP_SYS_NICE (root, or a raised
  RLIMIT_NICE); without it the thread silently keeps the normal priority. Not SCHED_FIFO: a real-time
  thread in a terminal program is more than a console should ask for.
"""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import sys
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from console import priority

#: A frame later than this (in frames) shifts the rest of the schedule rather than catching up.
LATE_SHIFT_FRAMES = 0.5
#: GIL switch interval while a stream runs (Python's default is 5 ms).
SWITCH_INTERVAL_S = 0.0002
#: Longest ``cancel()`` waits for a frame being written to finish.
CANCEL_WAIT_S = 0.02



@dataclasses.dataclass(frozen=True)
class Setpoint:
    """One frame for the wire: pulses by channel reached in ``move_ms``, and the joint angles behind them.

    ``joints`` are the exact angles (degrees, JOINTS order) the pulses were computed from, so whoever hears
    about the frame never has to turn 1 us-rounded pulses back into angles. Empty when unknown (raw pulses).
    """

    pulses: tuple[int, ...]
    move_ms: int
    joints: tuple[float, ...] = ()


@dataclasses.dataclass(frozen=True)
class SentFrame:
    """A frame the streamer handed to the wire: which one, what, when it was written and when it was due."""

    index: int
    setpoint: Setpoint
    sent_at: float  # time.monotonic()
    deadline: float
    stream_cancelled: bool = False  # the stream was cancelled before this report reached the loop


class SetpointSource(Protocol):
    """What the streamer streams. Both methods run in the streamer's thread."""

    def due(self, index: int) -> float | None:
        """Seconds after the stream's start when frame ``index`` is due; None: there is no such frame."""

    def take(self, index: int) -> Setpoint | None:
        """Frame ``index``, asked at its deadline (a live source computes it now); None: the source ended."""


class PlannedSetpoints:
    """A precomputed pass: frame i is ``pulses[i]`` at ``times_s[i]`` with ``move_ms[i]`` (and ``joints[i]``)."""

    def __init__(self, pulses: np.ndarray, times_s: np.ndarray, move_ms: np.ndarray,
                 joints: np.ndarray | None = None) -> None:
        self.pulses, self.times_s, self.move_ms, self.joints = pulses, times_s, move_ms, joints

    @classmethod
    def from_pulses(cls, pulses_per_frame: np.ndarray, frame_s: float, move_ms: int | np.ndarray, *,
                    times_s: np.ndarray | None = None, joints: np.ndarray | None = None) -> PlannedSetpoints:
        """Validate raw frames: (frames, channels) pulses 0..65535, non-decreasing times (default i*frame_s)."""
        pulses = np.asarray(pulses_per_frame)
        if pulses.ndim != 2 or pulses.shape[1] == 0:
            raise ValueError(f"pulses_per_frame must be (frames, channels), got shape {pulses.shape}")
        if np.any(pulses < 0) or np.any(pulses > 0xFFFF):
            raise ValueError("pulses must be 0..65535 us")
        n = len(pulses)
        times = np.arange(n) * frame_s if times_s is None else np.asarray(times_s, dtype=float)
        if times.shape != (n,) or (n > 1 and np.any(np.diff(times) < 0)):
            raise ValueError("times_s must give one non-decreasing time per frame")
        moves = np.broadcast_to(np.asarray(move_ms, dtype=int), (n,))
        return cls(pulses.astype(int), times, moves, joints)

    def __len__(self) -> int:
        return len(self.pulses)

    @property
    def duration(self) -> float:
        return float(self.times_s[-1]) if len(self) else 0.0

    def due(self, index: int) -> float | None:
        return float(self.times_s[index]) if index < len(self) else None

    def take(self, index: int) -> Setpoint:
        joints = tuple(float(v) for v in self.joints[index]) if self.joints is not None else ()
        return Setpoint(tuple(int(p) for p in self.pulses[index]), int(self.move_ms[index]), joints)


#: ``send(handle, pulses_by_channel, move_ms, at)``: put one setpoint on the wire at ``at`` (``time.monotonic()``,
#: ``lead_s`` after the call); runs in the streamer's thread. Returns when it was written (or handed over);
#: None: not written, because ``handle`` was cancelled meanwhile (the stream ends, the frame is not reported).
Send = Callable[["StreamHandle", tuple[int, ...], int, float], "float | None"]
#: ``on_frame(frame)``: called on the event loop after a frame was sent.
OnFrame = Callable[[SentFrame], None]


class StreamHandle:
    """One running stream: what was sent when, and the way to end it.

    ``send_times[i]`` and ``deadlines[i]`` are ``time.monotonic()`` (the clock asyncio's ``loop.time()`` uses)
    of frame i's hand-over to the wire and of its (possibly shifted) deadline; ``dues[i]`` its time in the
    source's own schedule (s from the start, unshifted: what jitter is measured against); ``sent[i]`` the setpoint.
    """

    def __init__(self, source: SetpointSource, start_at: float, frame_s: float,
                 loop: asyncio.AbstractEventLoop | None, on_frame: OnFrame | None, lead_s: float = 0.0,
                 on_cancel: Callable[[], None] | None = None) -> None:
        self.source = source
        self.start_at = start_at
        self.frame_s = frame_s
        self.lead_s = lead_s  # the thread takes each frame this long before its deadline and hands it over
        self._on_cancel = on_cancel  # drops a frame handed over and still waiting for its deadline
        self.send_times: list[float] = []
        self.deadlines: list[float] = []
        self.dues: list[float] = []
        self.sent: list[Setpoint] = []
        self.late_frames = 0
        self.shift_s = 0.0  # how far late frames pushed the schedule back
        self.last_due = 0.0  # the schedule time (s from start) of the last frame sent
        self.exhausted = False  # the source said it has no more frames (as opposed to cancelled or failed)
        self.done = threading.Event()  # set when the thread has finished (all sent, cancelled or failed)
        self.error: BaseException | None = None
        self.lock = threading.Lock()  # held while a frame is being sent; cancel() takes it too
        self._cancelled = False
        self._wake = threading.Event()
        self._loop = loop
        self._on_frame = on_frame
        self._finished: asyncio.Future[bool] | None = loop.create_future() if loop is not None else None

    @property
    def frames_sent(self) -> int:
        return len(self.send_times)

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    @property
    def completed(self) -> bool:
        """The source ran out of frames and every one was sent (not cancelled, no error)."""
        return self.done.is_set() and self.exhausted and not self._cancelled and self.error is None

    @property
    def end_at(self) -> float:
        """The deadline of the last frame sent, after any shift: where a following stream starts counting."""
        return self.start_at + self.shift_s + self.last_due

    def cancel(self) -> None:
        """No new frame of this stream starts after this; a send in progress (~0.1 ms) is waited for.

        The wait is bounded (``CANCEL_WAIT_S``): a port that stopped draining must not freeze the caller, the
        event loop, which is about to send a stop. Even then the order on the wire holds: a frame already
        writing holds the port's write lock, which the stop's write waits for, and one that had not got that
        far is dropped there, because ``send`` checks ``cancelled`` under that lock.
        """
        self._cancelled = True  # checked under the lock before every send
        self._wake.set()
        if self._on_cancel is not None:
            self._on_cancel()  # a frame handed over for its deadline is dropped, not waited for
        if self.lock.acquire(timeout=CANCEL_WAIT_S):
            self.lock.release()

    async def wait(self) -> bool:
        """Wait on the loop until the thread has finished; True when the stream completed."""
        if self._finished is not None:
            return await self._finished
        await asyncio.get_running_loop().run_in_executor(None, self.done.wait)
        return self.completed

    # --- the thread ---------------------------------------------------------------------------------------

    def _run(self, send: Send) -> None:
        priority.raise_thread_priority(priority.STREAMER_NICE)
        _raise_switch_rate()
        _hold_gc()
        try:
            index = 0
            while self._send_next(index, send):
                index += 1
        except BaseException as exc:  # the port died under us: the owner's loop sees it through _finished
            self.error = exc
        finally:
            _release_gc()
            _restore_switch_rate()
            self.done.set()
            if self._finished is not None:
                self._call_on_loop(self._resolve)

    def _send_next(self, index: int, send: Send) -> bool:
        """Wait for frame ``index``'s deadline, then take it from the source and send it; False: stream over."""
        due = self.source.due(index)
        if due is None:
            self.exhausted = True
            return False
        deadline = self._wait_until(self.start_at + self.shift_s + due - self.lead_s) + self.lead_s
        if self._cancelled:
            return False
        setpoint = self.source.take(index)
        if setpoint is None:
            self.exhausted = True
            return False
        with self.lock:
            if self._cancelled:
                return False
            sent_at = send(self, setpoint.pulses, setpoint.move_ms, deadline)
            if sent_at is None:
                return False  # cancelled while it waited for the wire: nothing went out
            self.send_times.append(sent_at)
            self.deadlines.append(deadline)
            self.dues.append(due)
            self.sent.append(setpoint)
            self.last_due = due
        if self._on_frame is not None and self._loop is not None:
            self._call_on_loop(self._report, SentFrame(index, setpoint, sent_at, deadline))
        _collect_young()
        return True

    def sleep_until(self, at: float) -> None:
        """Sleep until ``at`` (``time.monotonic()``), or until the stream is cancelled."""
        while not self._cancelled:
            left = at - time.monotonic()
            if left <= 0:
                return
            self._wake.wait(left)

    def _wait_until(self, deadline: float) -> float:
        """Sleep until ``deadline`` (or cancel); a frame too late shifts the rest of the schedule. The deadline."""
        self.sleep_until(deadline)
        now = time.monotonic()
        if now - deadline > LATE_SHIFT_FRAMES * self.frame_s:
            self.shift_s += now - deadline
            self.late_frames += 1
            deadline = now
        return deadline

    def _report(self, frame: SentFrame) -> None:
        """On the loop: ``on_frame(frame)``, marked when the stream was cancelled before the report got here."""
        assert self._on_frame is not None
        self._on_frame(dataclasses.replace(frame, stream_cancelled=True) if self._cancelled else frame)

    def _resolve(self) -> None:
        if self._finished is not None and not self._finished.done():
            self._finished.set_result(self.completed)

    def _call_on_loop(self, fn: Callable[..., None], *args: object) -> None:
        assert self._loop is not None
        try:
            self._loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # the loop was closed: nobody is listening any more
            pass


def start_stream(send: Send, source: SetpointSource, frame_s: float, *, start_at: float | None = None,
                 on_frame: OnFrame | None = None, name: str = "setpoint-stream", lead_s: float = 0.0,
                 on_cancel: Callable[[], None] | None = None) -> StreamHandle:
    """Start the thread: frame i leaves at ``start_at + source.due(i)`` (``start_at`` default: now).

    ``lead_s``: the thread takes each frame that long before its deadline and ``send`` waits for the deadline
    (ArmLink's frame writer process); ``on_cancel`` runs in ``cancel()`` to drop a frame ``send`` is waiting
    with. Call it on the event loop that should hear ``on_frame`` (or from no loop at all: then no callbacks).
    """
    try:
        loop: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
    except RuntimeError:
        loop = None
    handle = StreamHandle(source, time.monotonic() if start_at is None else start_at, frame_s, loop, on_frame,
                          lead_s, on_cancel)
    threading.Thread(target=handle._run, args=(send,), name=name, daemon=True).start()
    return handle


# The switch interval is process-wide: count the running streams and restore the old value after the last.
_switch_lock = threading.Lock()
_switch_users = 0
_switch_saved = 0.005


def _raise_switch_rate() -> None:
    global _switch_users, _switch_saved
    with _switch_lock:
        if _switch_users == 0:
            _switch_saved = sys.getswitchinterval()
            sys.setswitchinterval(min(_switch_saved, SWITCH_INTERVAL_S))
        _switch_users += 1


def _restore_switch_rate() -> None:
    global _switch_users
    with _switch_lock:
        _switch_users -= 1
        if _switch_users == 0:
            sys.setswitchinterval(_switch_saved)


# Garbage collection: off while any stream runs (if it was on), young generations collected in the gaps.
_gc_users = 0
_gc_was_enabled = False


def _hold_gc() -> None:
    global _gc_users, _gc_was_enabled
    with _switch_lock:
        if _gc_users == 0:
            _gc_was_enabled = gc.isenabled()
            gc.disable()
        _gc_users += 1


def _release_gc() -> None:
    global _gc_users
    with _switch_lock:
        _gc_users -= 1
        if _gc_users == 0 and _gc_was_enabled:
            gc.enable()


def _collect_young() -> None:
    """What the automatic collector would do now, short of a full collection (a few ms at most)."""
    if not _gc_was_enabled:
        return  # the program turned collection off itself: leave it so
    threshold0, threshold1, _ = gc.get_threshold()
    count0, count1, _ = gc.get_count()
    if threshold0 and count0 > threshold0:
        gc.collect(1 if count1 >= threshold1 else 0)
