"""Plays motions on the arm link: a checked Plan, or a held jog key's tracker, one setpoint per servo frame.

Why a separate executor: planning is pure and can take its time; execution is about time only. Every motion
goes through one scheduler, the link's streamer thread (``console.link.streamer``): a plan pass is flattened
into an array of setpoints (``PlannedSetpoints``), a held key's tracker is a live source that computes each
frame when it is due (``TrackedSetpoints``). The thread sends frame i on its absolute deadline (the start
plus the sample's time), so scheduling jitter never accumulates into a slower motion and a busy event loop
(TUI renders) cannot delay a frame. A frame more than half a frame late shifts the rest of the schedule
instead of catching up (the streamer's one lateness rule; ``late_frames`` counts them).

Each sent frame is reported on the loop as a ``SentFrame``: the pulses, the exact joint angles they came from
and when they were written (``on_frame``), so nobody turns pulses back into angles.

Why ``move_ms`` is two frames, not one: the firmware's 20 ms servo frames and ours are not in phase (two
clocks), so now and then two setpoints land in one servo frame and none in the next. With ``move_ms`` = one
frame the firmware would jump two samples' worth in one frame: measured on armsim, up to 1.5 times the speed
limit. Interpolating each setpoint over two frames (``LEAD_FRAMES``) absorbs the beat and a frame of
jitter; the cost is a constant lag of about two frames (40 ms), and the final setpoint is still reached
exactly. The same lead is added to timed segments and to jog frames. What remains: when jitter still puts two
setpoints in one servo frame, that frame moves up to (1 + 1/LEAD_FRAMES) = 1.5 times a sample's step, and the
next one less; averaged over a few frames the speed limit holds (tests/test_execution_sim.py measures both).

Stop: ``stop()`` cancels the stream (no frame of it starts after ``cancel()`` returns), calls ``link.stop()``
at once (the link puts it ahead of every queue and drops unsent setpoints), and wakes the waiting coroutine.
Call it on the event loop's thread (from elsewhere: ``loop.call_soon_threadsafe``).

Slow links: one 6-channel line is about 46 bytes, 48 ms at 9600 baud, so streaming 50 setpoints a second
needs at least 38400 baud. Below that the executor sends *timed segments*: every k-th sample, with
``move_ms`` = k frames (plus the lead), k chosen so that a segment takes at least four line times on the wire.
The firmware's linear interpolation between segment points keeps the average speed of each segment, so no
limit is exceeded.

Last gate: before the first frame, every sample of every step is checked once more against the joint limits
and the table (vectorized: microseconds). A plan that fails is refused with ``UnsafePlan`` and nothing moves.
A tracker checks each of its samples itself (``console.arm.jog``) before it is sent.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from console.arm import safety, servo
from console.arm.jog import JogTracker, TipTracker
from console.arm.model import ArmModel
from console.arm.pulse_jog import PulseTracker
from console.arm.plan import Plan, PlanStep
from console.errors import UserError
from console.link.streamer import PlannedSetpoints, SentFrame, Setpoint, SetpointSource, StreamHandle

#: Below this baud rate the link cannot carry one setpoint per 20 ms frame: send timed segments.
STREAMING_MIN_BAUD = 38400
#: Bytes of one 6-channel setpoint line on the wire (SSC-32 text; binary frames are shorter).
LINE_BYTES = 46
#: A segment lasts at least this many line times, so the wire is never more than a quarter busy.
SEGMENT_LINE_TIMES = 4
#: Progress callbacks at most this often within a step (plus one at every step's start and end).
PROGRESS_PERIOD_S = 0.1
#: Each setpoint's move_ms reaches this many frames ahead (see the module docstring: phase beat).
LEAD_FRAMES = 2
#: Consecutive steps must join to within this (degrees), or the arm would jump between them.
JOIN_TOLERANCE_DEG = 0.01

Tracker = JogTracker | TipTracker | PulseTracker


class Link(Protocol):
    """What the executor needs from console.link.serial_link.ArmLink."""

    def stream(self, source: SetpointSource, frame_s: float, on_frame: Callable[[SentFrame], None] | None = None,
               *, start_at: float | None = None) -> StreamHandle: ...
    def stop(self) -> None: ...


class UnsafePlan(UserError):
    """A plan with a sample outside the limits or below the table reached the executor: nothing was sent."""


@dataclass(frozen=True)
class Progress:
    """Where a running plan is. ``fraction`` (of the whole pass) only grows; ``step_fraction`` per step."""

    label: str
    step_index: int
    step_count: int
    step_fraction: float
    fraction: float
    loop: int  # 0 for the plan's steps, 1, 2, ... for each pass of its loop_steps
    joints: tuple[float, ...]
    pulses: tuple[int, ...]

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "step": self.step_index + 1, "steps": self.step_count,
                "step_fraction": round(self.step_fraction, 4), "fraction": round(self.fraction, 4),
                "loop": self.loop}


ProgressCallback = Callable[[Progress], None]
FrameCallback = Callable[[SentFrame], None]


class TrackedSetpoints:
    """A held key's tracker as a live setpoint source: each frame is computed when it is due.

    Runs in the streamer's thread. ``tracker.retarget`` may be called from the loop meanwhile: it swaps the
    target array in one assignment and ``step()`` reads it once, so a new press is picked up at the next frame.
    """

    def __init__(self, tracker: Tracker, model: ArmModel, frame_s: float, move_ms: int) -> None:
        self.tracker = tracker
        self.model = model
        self.frame_s = frame_s
        self.move_ms = move_ms

    def due(self, index: int) -> float:
        return index * self.frame_s

    def take(self, index: int) -> Setpoint | None:
        if not self.tracker.step():
            return None
        if isinstance(self.tracker, PulseTracker):  # raw pulses (calibration): no angles to show
            return Setpoint(tuple(self.tracker.pulses), self.move_ms, ())
        q = self.tracker.q
        return Setpoint(tuple(servo.joints_to_pulses(self.model, q)), self.move_ms, tuple(float(v) for v in q))


class Executor:
    """Plays motions on one link, one at a time; ``stop()`` ends the current one within a frame.

    ``on_frame(SentFrame)`` hears about every frame sent, on the loop (the engine's `frame` event and state).
    """

    def __init__(self, link: Link, model: ArmModel, frame_s: float = 0.02, segment_s: float | None = None,
                 lead_frames: int = LEAD_FRAMES, on_frame: FrameCallback | None = None):
        self.link = link
        self.model = model
        self.frame_s = frame_s
        self.lead_frames = max(1, int(lead_frames))
        self.segment_s = segment_s if segment_s is not None else _segment_for(link, frame_s)
        self.on_frame = on_frame
        self.stopped = False
        self.running = False
        self.last_joints: np.ndarray | None = None  # the last sample actually sent
        self.frames_sent = 0
        self.late_frames = 0  # frames sent more than half a frame late (the schedule was re-anchored)
        self.send_times: list[float] = []  # time.monotonic() of each send of the current run (jitter figures)
        self._wake: asyncio.Future[None] | None = None
        self._stream: StreamHandle | None = None
        self._last_sent = 0.0
        self._last_move_s = 0.0

    @property
    def streaming(self) -> bool:
        """True when one setpoint goes out per frame; False when sending timed segments (slow links)."""
        return self.segment_s <= self.frame_s + 1e-9

    @property
    def move_ms(self) -> int:
        """``move_ms`` of a frame-rate setpoint: one frame plus the lead."""
        return int(round(self.frame_s * self.lead_frames * 1000))

    def stop(self) -> None:
        """Halt now: no further setpoint from this executor, the link's stop jumps its queue."""
        self.stopped = True
        if self._stream is not None:
            self._stream.cancel()
        self.link.stop()
        if self._wake is not None and not self._wake.done():
            self._wake.set_result(None)

    async def run(self, plan: Plan, on_progress: ProgressCallback | None = None) -> bool:
        """Play ``plan``; True when every setpoint was sent and the last one had time to land, False if stopped.

        A plan with ``loop_steps`` repeats them until stopped, so it only ever returns False.
        """
        self._check(plan)
        self._begin()
        try:
            stride = max(1, math.ceil(self.segment_s / self.frame_s - 1e-9))
            count = len(plan.steps) + len(plan.loop_steps)
            start: float | None = time.monotonic()
            passes = _passes(plan)
            for steps, offset, loop_pass, first in passes:
                frames = _flatten(self.model, steps, first, self.frame_s, self.lead_frames, stride)
                start = await self._stream_pass(frames, start, _PassInfo(offset, count, loop_pass), on_progress)
                if start is None:
                    return False
            return await self._landed()
        finally:
            self._end()

    async def follow(self, tracker: Tracker) -> bool:
        """Stream a held key's tracker until it arrives (True), or is stopped or meets a problem (False).

        ``tracker.retarget(goal)`` moves its goal while it runs (a held key's next press).
        """
        self._begin()
        try:
            source = TrackedSetpoints(tracker, self.model, self.frame_s, self.move_ms)
            handle = self.link.stream(source, self.frame_s, self._seen(None, None, None))
            self._stream = handle
            completed = await self._finish(handle)
            if not completed:
                return False
            return await self._landed() and tracker.problem is None
        finally:
            self._end()

    # ------------------------------------------------------------------------------------------ internals

    def _begin(self) -> None:
        if self.running:
            raise RuntimeError("the executor is already running a motion: stop it first")
        self.stopped, self.running = False, True
        self.send_times = []
        self._last_sent, self._last_move_s = time.monotonic(), 0.0

    def _end(self) -> None:
        self.running = False
        self._wake = None
        self._stream = None

    async def _landed(self) -> bool:
        """Let the last setpoint land (it was sent with move_ms ahead of it) before calling the motion done."""
        await self._sleep_until(self._last_sent + self._last_move_s)
        return not self.stopped

    async def _finish(self, handle: StreamHandle) -> bool:
        """Wait for a stream to end; True when it completed, False when stopped; a port error is raised."""
        completed = await handle.wait()
        self.late_frames += handle.late_frames
        if handle.error is not None and not self.stopped:
            raise handle.error
        return completed and not self.stopped

    def _check(self, plan: Plan) -> None:
        joins = list(zip(plan.steps, plan.steps[1:]))
        if plan.loop_steps:
            joins += [(plan.steps[-1], plan.loop_steps[0]), (plan.loop_steps[-1], plan.loop_steps[0])]
            joins += list(zip(plan.loop_steps, plan.loop_steps[1:]))
        for previous, step in joins:
            if np.max(np.abs(step.trajectory.start - previous.trajectory.goal)) > JOIN_TOLERANCE_DEG:
                raise UnsafePlan(f"refused to run '{plan.description}': step '{step.label}' does not start "
                                 f"where '{previous.label}' ends (the arm would jump)")
        for step in plan.all_steps():
            i = safety.first_unsafe(self.model, step.trajectory.joints)
            if i is not None:
                problems = safety.check_joints(self.model, step.trajectory.joints[i]) or ["unsafe pose"]
                raise UnsafePlan(f"refused to run '{plan.description}': step '{step.label}' sample {i}: "
                                 f"{problems[0]}")

    async def _stream_pass(self, frames: _Pass, start: float, info: _PassInfo,
                           on_progress: ProgressCallback | None) -> float | None:
        """Stream one pass; the (shifted) time its last frame was due, or None when stopped."""
        if self.stopped:
            return None
        if len(frames.setpoints) == 0:
            for n in range(len(frames.steps)):  # zero moves only: nothing to send, still report each step
                if on_progress is not None:
                    on_progress(frames.progress(self.model, n, None, info))
            return start + frames.duration
        handle = self.link.stream(frames.setpoints, self.frame_s, self._seen(frames, info, on_progress),
                                  start_at=start)
        self._stream = handle
        if not await self._finish(handle):
            return None
        return start + handle.shift_s + frames.duration

    def _seen(self, frames: _Pass | None, info: _PassInfo | None,
              on_progress: ProgressCallback | None) -> FrameCallback:
        """The callback that hears about each sent frame on the loop: counters, progress, the owner's on_frame."""
        last_report = [-1e9]

        def on_frame(frame: SentFrame) -> None:
            self.frames_sent += 1
            self.send_times.append(frame.sent_at)
            self.last_joints = np.array(frame.setpoint.joints, dtype=float)
            self._last_sent, self._last_move_s = frame.sent_at, frame.setpoint.move_ms / 1000
            if self.on_frame is not None:
                self.on_frame(frame)
            if frames is None or info is None or on_progress is None:
                return
            i = frame.index
            if frames.edge[i] or frame.sent_at - last_report[0] >= PROGRESS_PERIOD_S:
                last_report[0] = frame.sent_at
                on_progress(frames.progress(self.model, int(frames.step[i]), i, info))

        return on_frame

    async def _sleep_until(self, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        delay = deadline - time.monotonic()
        if delay <= 0 or self.stopped:
            return
        wake: asyncio.Future[None] = loop.create_future()
        self._wake = wake
        handle = loop.call_later(delay, _wake_up, wake)
        try:
            await wake
        finally:
            handle.cancel()


def _wake_up(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


def _passes(plan: Plan):
    """(steps, step offset, loop pass, first) for the plan's steps, then every pass of its loop, forever."""
    yield plan.steps, 0, 0, True
    loop_pass = 0
    while plan.loop_steps:
        loop_pass += 1
        yield plan.loop_steps, len(plan.steps), loop_pass, False


@dataclass(frozen=True)
class _PassInfo:
    """Where a pass sits in its plan, for progress: step offset, step count, loop pass (0: the plan's steps)."""

    offset: int
    count: int
    loop_pass: int


@dataclass
class _Pass:
    """One pass of a plan as the streamer sends it, and what progress needs to know about each frame."""

    setpoints: PlannedSetpoints
    step: np.ndarray  # (frames,) index of the step within the pass
    sample: np.ndarray  # (frames,) index of the sample within its step
    edge: np.ndarray  # (frames,) bool: first or last setpoint of its step (always reported)
    steps: Sequence[PlanStep]
    step_starts: np.ndarray  # (steps,) s from the pass's start
    duration: float

    def progress(self, model: ArmModel, n: int, i: int | None, info: _PassInfo) -> Progress:
        step = self.steps[n]
        traj = step.trajectory
        k = len(traj) - 1 if i is None else int(self.sample[i])
        step_fraction = traj.times[k] / traj.duration if traj.duration > 0 else 1.0
        total = self.duration
        fraction = (self.step_starts[n] + traj.times[k]) / total if total > 0 else (n + 1) / len(self.steps)
        pulses = servo.joints_to_pulses(model, traj.joints[k])
        return Progress(step.label, info.offset + n, info.count, float(step_fraction), float(min(1.0, fraction)),
                        info.loop_pass, tuple(float(v) for v in traj.joints[k]), tuple(pulses))


def _sample_indices(length: int, opening: bool, stride: int) -> list[int]:
    """Which samples of a step are sent: every ``stride``-th and the last; sample 0 only to open a plan
    (every later step's sample 0 repeats the previous goal)."""
    last = length - 1
    indices = list(range(0 if opening else 1, last + 1, stride))
    if indices and indices[-1] != last:
        indices.append(last)
    return indices


def _flatten(model: ArmModel, steps: Sequence[PlanStep], first: bool, frame_s: float, lead_frames: int,
             stride: int = 1) -> _Pass:
    """The setpoints of one pass, with each one's move_ms: the interval since the previous one plus the lead."""
    times, moves, joints, step_of, sample_of, edge = [], [], [], [], [], []
    starts, t0 = [], 0.0
    prev_t: float | None = None if first else 0.0  # a loop pass continues from the previous pass's goal
    for n, step in enumerate(steps):
        traj = step.trajectory
        starts.append(t0)
        indices = _sample_indices(len(traj), first and n == 0, stride)
        for k in indices:
            t = t0 + float(traj.times[k])
            interval = frame_s if prev_t is None else max(t - prev_t, 0.001)
            moves.append(int(round((interval + (lead_frames - 1) * frame_s) * 1000)))
            times.append(t)
            joints.append(traj.joints[k])
            step_of.append(n)
            sample_of.append(k)
            edge.append(k == indices[0] or k == len(traj) - 1)
            prev_t = t
        t0 += traj.duration
    q = np.array(joints, dtype=float) if joints else np.zeros((0, 6))
    pulse_rows = np.array([servo.joints_to_pulses(model, row) for row in q], dtype=int).reshape(len(q), -1)
    setpoints = PlannedSetpoints(pulse_rows, np.array(times, dtype=float), np.array(moves, dtype=int), q)
    return _Pass(setpoints, np.array(step_of, dtype=int), np.array(sample_of, dtype=int),
                 np.array(edge, dtype=bool), steps, np.array(starts, dtype=float), t0)


def _segment_for(link: Any, frame_s: float) -> float:
    """Segment length for the link's baud rate: one frame when streaming fits, longer below 38400 baud."""
    baud = getattr(link, "baud", None)
    if not isinstance(baud, (int, float)) or baud <= 0 or baud >= STREAMING_MIN_BAUD:
        return frame_s
    line_s = LINE_BYTES * 10 / baud
    return max(frame_s, math.ceil(SEGMENT_LINE_TIMES * line_s / frame_s) * frame_s)
