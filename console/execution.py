"""Streams a checked Plan to the arm link, one setpoint per servo frame, and stops within one frame.

Why a separate executor: planning is pure and can take its time; execution is about time only. The plan's
samples are sent on absolute deadlines (``loop.time()`` of the start plus the sample's time), so scheduling
jitter never accumulates into a slower motion; each setpoint carries ``move_ms``, the time the firmware takes
to interpolate to it, so the servos move smoothly between setpoints.

Why ``move_ms`` is two frames, not one: the firmware's 20 ms servo frames and ours are not in phase (two
clocks), so now and then two setpoints land in one servo frame and none in the next. With ``move_ms`` = one
frame the firmware would jump two samples' worth in one frame: measured on armsim, up to 1.5 times the speed
limit. Interpolating each setpoint over two frames (``LEAD_FRAMES``) absorbs the beat and a frame of
jitter; the cost is a constant lag of about two frames (40 ms), and the final setpoint is still reached
exactly. The same lead is added to timed segments. What remains: when jitter still puts two setpoints in one
servo frame, that frame moves up to (1 + 1/LEAD_FRAMES) = 1.5 times a sample's step, and the next one less;
averaged over a few frames the speed limit holds (tests/test_execution_sim.py measures both). A setpoint more
than half a frame late shifts the rest of the schedule instead of catching up (``late_frames`` counts them).

Stop: ``stop()`` sets a flag that the loop checks before every send, calls ``link.stop()`` at once (the link
puts it ahead of every queue and drops unsent setpoints), and wakes the sleeping loop. No setpoint is sent
after ``stop()`` returns. Call it on the event loop's thread (from elsewhere: ``loop.call_soon_threadsafe``).

Slow links: one 6-channel line is about 46 bytes, 48 ms at 9600 baud, so streaming 50 setpoints a second
needs at least 38400 baud. Below that the executor sends *timed segments*: every k-th sample, with
``move_ms`` = k frames (plus the lead), k chosen so that a segment takes at least four line times on the wire. The firmware's
linear interpolation between segment points keeps the average speed of each segment, so no limit is exceeded.

Timing off the loop: when the link offers ``stream()`` with ``direct_streaming`` (ArmLink on the binary board)
and the executor streams (not timed segments), a pass of the plan is flattened into one array of setpoints
and handed to the link's streamer thread, which sends each on its absolute ``time.monotonic()`` deadline
(the clock ``loop.time()`` reads) straight to the wire: a long TUI render on the loop no longer delays frames.
The loop only hears about frames afterwards (progress, ``send_times``, ``last_joints``), which may lag.
A link wrapper that forwards attributes (``__getattr__``) but taps ``send_targets`` keeps the loop path until
its class defines ``stream`` itself, so it never misses a frame it wants to see.

Last gate: before the first frame, every sample of every step is checked once more against the joint limits
and the table (vectorized: microseconds). A plan that fails is refused with ``UnsafePlan`` and nothing moves.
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
from console.arm.model import ArmModel
from console.arm.plan import Plan, PlanStep
from console.errors import UserError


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
#: A setpoint later than this (in frames) shifts the rest of the schedule rather than catching up.
LATE_SHIFT_FRAMES = 0.5
#: Consecutive steps must join to within this (degrees), or the arm would jump between them.
JOIN_TOLERANCE_DEG = 0.01


class Link(Protocol):
    """What the executor needs from console.link.serial_link.ArmLink."""

    def send_targets(self, pulses_by_channel: Sequence[int], move_ms: int) -> None: ...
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


class Executor:
    """Plays plans on one link. One plan at a time; ``stop()`` ends the current one within a frame."""

    def __init__(self, link: Link, model: ArmModel, frame_s: float = 0.02, segment_s: float | None = None,
                 lead_frames: int = LEAD_FRAMES):
        self.link = link
        self.model = model
        self.frame_s = frame_s
        self.lead_frames = max(1, int(lead_frames))
        self.segment_s = segment_s if segment_s is not None else _segment_for(link, frame_s)
        self.stopped = False
        self.running = False
        self.last_joints: np.ndarray | None = None  # the last sample actually sent
        self.frames_sent = 0
        self.late_frames = 0  # frames sent more than one frame period late (the schedule was re-anchored)
        self.send_times: list[float] = []  # loop.time() of each send of the current run (jitter figures)
        self._wake: asyncio.Future[None] | None = None
        self._stream: Any = None  # the link's StreamHandle while a pass is being streamed

    @property
    def streaming(self) -> bool:
        """True when one setpoint goes out per frame; False when sending timed segments (slow links)."""
        return self.segment_s <= self.frame_s + 1e-9

    @property
    def threaded(self) -> bool:
        """Setpoints are timed by the link's streamer thread rather than by the event loop."""
        return (self.streaming and callable(getattr(type(self.link), "stream", None))
                and bool(getattr(self.link, "direct_streaming", False)))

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
        if self.running:
            raise RuntimeError("the executor is already running a plan: stop it first")
        self._check(plan)
        loop = asyncio.get_running_loop()
        self.stopped, self.running = False, True
        self.send_times = []
        stride = max(1, math.ceil(self.segment_s / self.frame_s - 1e-9))
        count = len(plan.steps) + len(plan.loop_steps)
        clock = _Clock(loop.time(), self.frame_s)
        try:
            if self.threaded:
                return await self._run_threaded(plan, count, clock, on_progress)
            if not await self._play(plan.steps, 0, count, 0, stride, clock, on_progress, first=True):
                return False
            passes = 0
            while plan.loop_steps:
                passes += 1
                if not await self._play(plan.loop_steps, len(plan.steps), count, passes, stride, clock,
                                        on_progress, first=False):
                    return False
            # Let the last setpoint land (it was sent with move_ms ahead of it) before calling it done.
            await self._sleep_until(clock.last_send + clock.last_move_s)
            return not self.stopped
        finally:
            self.running = False
            self._wake = None
            self._stream = None

    # ------------------------------------------------------------------------------------------ internals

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
            safe = safety.check_joints_batch(self.model, step.trajectory.joints)
            if not np.all(safe):
                i = int(np.argmax(~safe))
                problems = safety.check_joints(self.model, step.trajectory.joints[i]) or ["unsafe pose"]
                raise UnsafePlan(f"refused to run '{plan.description}': step '{step.label}' sample {i}: "
                                 f"{problems[0]}")

    async def _play(self, steps: Sequence[PlanStep], offset: int, count: int, loop_pass: int, stride: int,
                    clock: _Clock, on_progress: ProgressCallback | None, first: bool) -> bool:
        loop = asyncio.get_running_loop()
        total = sum(s.trajectory.duration for s in steps)
        done_before = 0.0
        for n, step in enumerate(steps):
            traj = step.trajectory
            last = len(traj) - 1
            opening = first and n == 0
            # Sample 0 of every later step repeats the previous goal: it is not sent again.
            indices = list(range(0 if opening else 1, last + 1, stride))
            if indices and indices[-1] != last:
                indices.append(last)
            prev_t: float | None = None if opening else 0.0
            last_report = -1e9

            def report(i: int, now: float) -> None:
                step_fraction = traj.times[i] / traj.duration if traj.duration > 0 else 1.0
                fraction = (done_before + traj.times[i]) / total if total > 0 else (n + 1) / len(steps)
                pulses = servo.joints_to_pulses(self.model, traj.joints[i])
                on_progress(Progress(step.label, offset + n, count, float(step_fraction), float(min(1.0, fraction)),
                                     loop_pass, tuple(float(v) for v in traj.joints[i]), tuple(pulses)))

            if not indices and on_progress is not None:
                report(last, loop.time())  # a step with nothing new to send (a zero move)
            for i in indices:
                if self.stopped:
                    return False
                deadline = clock.step_start + traj.times[i]
                await self._sleep_until(deadline)
                if self.stopped:
                    return False
                now = loop.time()
                if now - deadline > LATE_SHIFT_FRAMES * self.frame_s:
                    # Behind (the loop was busy): shift the rest of the schedule instead of catching up,
                    # which would bunch setpoints into one servo frame and break the speed limit.
                    clock.step_start += now - deadline
                    self.late_frames += 1
                t = float(traj.times[i])
                interval = self.frame_s if prev_t is None else max(t - prev_t, 0.001)
                move_s = interval + (self.lead_frames - 1) * self.frame_s
                pulses = servo.joints_to_pulses(self.model, traj.joints[i])
                self.link.send_targets(pulses, int(round(move_s * 1000)))
                clock.last_send, clock.last_move_s = now, move_s
                self.send_times.append(now)
                self.frames_sent += 1
                self.last_joints = traj.joints[i].copy()
                prev_t = t
                if on_progress is not None and (i == indices[0] or i == last
                                                or now - last_report >= PROGRESS_PERIOD_S):
                    last_report = now
                    report(i, now)
            clock.step_start += traj.duration
            done_before += traj.duration
        return True

    async def _run_threaded(self, plan: Plan, count: int, clock: _Clock,
                            on_progress: ProgressCallback | None) -> bool:
        """Each pass (the steps, then every loop pass) goes to the link's streamer thread as one array."""
        start = time.monotonic()
        passes = [(plan.steps, 0, 0, True)]
        loop_pass = 0
        while passes:
            steps, offset, loop_pass, first = passes.pop()
            frames = _flatten(self.model, steps, first, self.frame_s, self.lead_frames)
            end = await self._stream_pass(frames, start, offset, count, loop_pass, clock, on_progress)
            if end is None:
                return False
            start = end
            if plan.loop_steps:
                passes.append((plan.loop_steps, len(plan.steps), loop_pass + 1, False))
        await self._sleep_until(clock.last_send + clock.last_move_s)
        return not self.stopped

    async def _stream_pass(self, frames: _Frames, start: float, offset: int, count: int, loop_pass: int,
                           clock: _Clock, on_progress: ProgressCallback | None) -> float | None:
        """Stream one pass; the (shifted) time its last frame was due, or None when stopped."""
        if len(frames.pulses) == 0:
            for n in range(frames.step_count):  # zero moves only: nothing to send, still report each step
                if on_progress is not None:
                    on_progress(frames.progress(self.model, n, None, offset, count, loop_pass))
            return start + frames.duration
        last_report = [-1e9]

        def on_frame(i: int, pulses: tuple[int, ...], sent_at: float) -> None:
            self.frames_sent += 1
            self.send_times.append(sent_at)
            self.last_joints = frames.joints[i].copy()
            clock.last_send, clock.last_move_s = sent_at, frames.move_ms[i] / 1000
            if on_progress is not None and (frames.edge[i] or sent_at - last_report[0] >= PROGRESS_PERIOD_S):
                last_report[0] = sent_at
                on_progress(frames.progress(self.model, int(frames.step[i]), i, offset, count, loop_pass))

        if self.stopped:
            return None
        handle = self.link.stream(frames.pulses, self.frame_s, frames.move_ms, on_frame,
                                  times_s=frames.times, start_at=start)
        self._stream = handle
        completed = await handle.wait()
        self.late_frames += handle.late_frames
        if handle.error is not None and not self.stopped:
            raise handle.error
        if self.stopped or not completed:
            return None
        return start + handle.shift_s + frames.duration

    async def _sleep_until(self, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        if deadline <= loop.time() or self.stopped:
            return
        wake: asyncio.Future[None] = loop.create_future()
        self._wake = wake
        handle = loop.call_at(deadline, _wake_up, wake)
        try:
            await wake
        finally:
            handle.cancel()


def _wake_up(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


class _Clock:
    """Absolute schedule of a run: where the current step's time 0 lies on ``loop.time()``."""

    def __init__(self, start: float, frame_s: float) -> None:
        self.step_start = start
        self.frame_s = frame_s
        self.last_send = start
        self.last_move_s = 0.0


@dataclass
class _Frames:
    """One pass of a plan as the streamer sends it: a row per setpoint, and what progress needs to know."""

    pulses: np.ndarray  # (frames, 6) us by channel
    times: np.ndarray  # (frames,) s from the pass's start
    move_ms: np.ndarray  # (frames,) int
    joints: np.ndarray  # (frames, 6) degrees
    step: np.ndarray  # (frames,) index of the step within the pass
    sample: np.ndarray  # (frames,) index of the sample within its step
    edge: np.ndarray  # (frames,) bool: first or last setpoint of its step (always reported)
    steps: Sequence[PlanStep]
    step_starts: np.ndarray  # (steps,) s from the pass's start
    duration: float

    @property
    def step_count(self) -> int:
        return len(self.steps)

    def progress(self, model: ArmModel, n: int, i: int | None, offset: int, count: int, loop_pass: int) -> Progress:
        step = self.steps[n]
        traj = step.trajectory
        k = len(traj) - 1 if i is None else int(self.sample[i])
        step_fraction = traj.times[k] / traj.duration if traj.duration > 0 else 1.0
        total = self.duration
        fraction = (self.step_starts[n] + traj.times[k]) / total if total > 0 else (n + 1) / len(self.steps)
        pulses = servo.joints_to_pulses(model, traj.joints[k])
        return Progress(step.label, offset + n, count, float(step_fraction), float(min(1.0, fraction)), loop_pass,
                        tuple(float(v) for v in traj.joints[k]), tuple(pulses))


def _flatten(model: ArmModel, steps: Sequence[PlanStep], first: bool, frame_s: float, lead_frames: int) -> _Frames:
    """The setpoints of one pass, as ``_play`` would send them: sample 0 of later steps is not sent again."""
    times, moves, joints, step_of, sample_of, edge = [], [], [], [], [], []
    starts, t0 = [], 0.0
    prev_t: float | None = None if first else 0.0  # a loop pass continues from the previous pass's goal
    for n, step in enumerate(steps):
        traj = step.trajectory
        starts.append(t0)
        indices = list(range(0 if (first and n == 0) else 1, len(traj)))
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
    if joints:
        q = np.array(joints, dtype=float)
        pulse_rows = np.array([servo.joints_to_pulses(model, row) for row in q], dtype=int)
    else:
        q, pulse_rows = np.zeros((0, 6)), np.zeros((0, 6), dtype=int)
    return _Frames(pulse_rows, np.array(times, dtype=float), np.array(moves, dtype=int), q,
                   np.array(step_of, dtype=int), np.array(sample_of, dtype=int), np.array(edge, dtype=bool),
                   steps, np.array(starts, dtype=float), t0)


def _segment_for(link: Any, frame_s: float) -> float:
    """Segment length for the link's baud rate: one frame when streaming fits, longer below 38400 baud."""
    baud = getattr(link, "baud", None)
    if not isinstance(baud, (int, float)) or baud <= 0 or baud >= STREAMING_MIN_BAUD:
        return frame_s
    line_s = LINE_BYTES * 10 / baud
    return max(frame_s, math.ceil(SEGMENT_LINE_TIMES * line_s / frame_s) * frame_s)
