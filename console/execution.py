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

Last gate: before the first frame, every sample of every step is checked once more against the joint limits
and the table (vectorized: microseconds). A plan that fails is refused with ``UnsafePlan`` and nothing moves.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from console.arm import safety, servo
from console.arm.actions import Plan, PlanStep
from console.arm.model import ArmModel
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

    @property
    def streaming(self) -> bool:
        """True when one setpoint goes out per frame; False when sending timed segments (slow links)."""
        return self.segment_s <= self.frame_s + 1e-9

    def stop(self) -> None:
        """Halt now: no further setpoint from this executor, the link's stop jumps its queue."""
        self.stopped = True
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


def _segment_for(link: Any, frame_s: float) -> float:
    """Segment length for the link's baud rate: one frame when streaming fits, longer below 38400 baud."""
    baud = getattr(link, "baud", None)
    if not isinstance(baud, (int, float)) or baud <= 0 or baud >= STREAMING_MIN_BAUD:
        return frame_s
    line_s = LINE_BYTES * 10 / baud
    return max(frame_s, math.ceil(SEGMENT_LINE_TIMES * line_s / frame_s) * frame_s)
