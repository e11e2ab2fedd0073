"""The executor's scheduling contract, observed on an in-process recording link.

The recording link is a test double on purpose, but only its wire is: it streams through the real streamer
thread (``console.link.streamer.start_stream``) and records each setpoint where ArmLink would write it, so the
test sees exactly *which* setpoints the scheduler sent and *when*. What the real link and the simulated
firmware make of them is tested in test_execution_sim.py.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from console.arm import actions, motion, servo
from console.arm.model import ArmModel
from console.arm.plan import Plan, PlanStep
from console.execution import Executor, Progress, UnsafePlan
from console.link.streamer import start_stream
from tests.helpers import wait_until_async

MODEL = ArmModel.lynx6()
HOME = np.array(MODEL.home)
LIMITS = motion.MotionLimits()


class RecordingLink:
    """The executor's Link, with the real streamer thread and a wire that records (time, pulses, move_ms)."""

    def __init__(self, baud: int = 115200) -> None:
        self.baud = baud
        self.sent: list[tuple[float, list[int], int]] = []
        self.stops: list[float] = []
        self.stream_handle = None

    def stream(self, source, frame_s, on_frame=None, *, start_at=None):
        if self.stream_handle is not None:
            self.stream_handle.cancel()
        self.stream_handle = start_stream(self._write, source, frame_s, start_at=start_at, on_frame=on_frame)
        return self.stream_handle

    def _write(self, handle, pulses, move_ms, at) -> float:
        self.sent.append((time.monotonic(), list(pulses), move_ms))
        return time.monotonic()

    def stop(self):
        if self.stream_handle is not None:
            self.stream_handle.cancel()
        self.stops.append(time.monotonic())


def sent_pulses(link: RecordingLink) -> np.ndarray:
    return np.array([p for _, p, _ in link.sent], dtype=float)


def expected_pulses(plan: Plan) -> np.ndarray:
    rows = [plan.steps[0].trajectory.joints[0]]
    for step in plan.steps:
        rows.extend(step.trajectory.joints[1:])
    return np.array([servo.joints_to_pulses(MODEL, q) for q in rows], dtype=float)


async def test_every_sample_goes_out_once_in_order_never_early():
    plan = actions.nod(MODEL, LIMITS, HOME)
    link = RecordingLink()
    ex = Executor(link, MODEL)
    started = time.monotonic()
    assert await ex.run(plan) is True
    np.testing.assert_array_equal(sent_pulses(link), expected_pulses(plan))
    assert {ms for _, _, ms in link.sent} == {40}  # two frames: see LEAD_FRAMES
    # Absolute deadlines: sample k never leaves before start + k frames.
    for k, (t, _, _) in enumerate(link.sent):
        assert t - started >= k * 0.02 - 0.002
    np.testing.assert_allclose(ex.last_joints, plan.goal)
    assert link.stops == []


async def test_wire_pulses_respect_the_limits_within_the_rounding_tolerance():
    plan = actions.dance(MODEL, LIMITS.with_scale(1.0), HOME)
    link = RecordingLink()
    ex = Executor(link, MODEL, segment_s=0.02)
    ex_task = asyncio.create_task(ex.run(plan))
    await wait_until_async(lambda: len(link.sent) >= 150, 30, "3 s of the dance sent")  # plenty; stop the rest
    ex.stop()
    assert await ex_task is False
    pulses = sent_pulses(link)
    lo = np.array([j.servo.min_us for j in MODEL.joints])
    hi = np.array([j.servo.max_us for j in MODEL.joints])
    assert np.all(pulses >= lo) and np.all(pulses <= hi)
    us_per_deg = np.array([j.servo.us_per_deg for j in MODEL.joints])
    per_frame = np.abs(np.diff(pulses, axis=0))
    # Rounding to whole microseconds adds at most 1 us per frame to the exact sample difference.
    assert np.all(per_frame <= LIMITS.speed * us_per_deg * 0.02 + 1.0)


async def test_stop_halts_within_one_frame_and_sends_nothing_after():
    plan = actions.wave(MODEL, LIMITS, HOME)
    link = RecordingLink()
    ex = Executor(link, MODEL)
    counts_at_stop = []

    def on_progress(p: Progress) -> None:
        if p.label == "wave 2 out" and not counts_at_stop:
            ex.stop()
            counts_at_stop.append(len(link.sent))

    assert await ex.run(plan, on_progress) is False
    assert len(link.sent) == counts_at_stop[0]  # not one setpoint after stop()
    assert len(link.stops) == 1 and ex.stopped
    np.testing.assert_array_equal(servo.joints_to_pulses(MODEL, ex.last_joints), link.sent[-1][1])


@pytest.mark.timing  # the stop ends the run well within 0.5 s
async def test_stop_wakes_a_sleeping_run_at_once():
    plan = Plan([PlanStep("wait", motion.hold(HOME, 5.0))], "hold still")
    link = RecordingLink()
    ex = Executor(link, MODEL)
    task = asyncio.create_task(ex.run(plan))
    await wait_until_async(lambda: link.sent, 5, "the run started (its first frame sent)")
    with pytest.raises(RuntimeError, match="already running"):
        await ex.run(plan)  # one plan at a time
    t0 = time.monotonic()
    ex.stop()
    assert await task is False
    assert time.monotonic() - t0 < 0.5  # not the remaining ~4.9 s
    assert len(link.sent) < 10


async def test_an_unsafe_plan_is_refused_before_the_first_frame():
    start = HOME + [10, 0, 0, 0, 0, 0]
    bad = start.copy()
    bad[1] = 0.0  # shoulder below its limit
    traj = motion.Trajectory(np.array([0.0, 0.02, 0.04]), np.vstack((start, (start + bad) / 2, bad)))
    plan = Plan([PlanStep("ok", motion.joint_move(MODEL, LIMITS, HOME, start)),
                 PlanStep("into the limit", traj)], "bad plan")
    link = RecordingLink()
    with pytest.raises(UnsafePlan, match="step 'into the limit' sample 1: fingertip .* below the table"):
        await Executor(link, MODEL).run(plan)
    assert link.sent == []
    # Steps that do not join up would jump: refused too.
    gap = Plan([PlanStep("a", motion.joint_move(MODEL, LIMITS, HOME, start)),
                PlanStep("b", motion.joint_move(MODEL, LIMITS, HOME, HOME))], "gap")
    with pytest.raises(UnsafePlan, match="does not start where"):
        await Executor(link, MODEL).run(gap)
    assert link.sent == []


async def test_progress_is_labelled_per_step_and_only_grows():
    plan = actions.pick_plan(MODEL, LIMITS, HOME, actions.Spot(actions.DEFAULT_PICK_XYZ))
    events: list[Progress] = []
    assert await Executor(RecordingLink(), MODEL).run(plan, events.append)
    labels = []
    for e in events:
        if not labels or labels[-1] != e.label:
            labels.append(e.label)
    assert labels == [s.label for s in plan.steps]
    fractions = [e.fraction for e in events]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    for label in labels:  # each step is reported when it ends
        assert max(e.step_fraction for e in events if e.label == label) == pytest.approx(1.0)


async def test_slow_links_get_timed_segments():
    plan = actions.turn(MODEL, LIMITS, HOME, "left", 40)
    link = RecordingLink(baud=9600)
    ex = Executor(link, MODEL)
    assert not ex.streaming and ex.segment_s == pytest.approx(0.2)
    assert await ex.run(plan)
    moves = [ms for _, _, ms in link.sent]
    assert len(link.sent) < len(plan.steps[0].trajectory) / 5
    segments = [ms - 20 for ms in moves]  # each move_ms carries one frame of lead (LEAD_FRAMES = 2)
    assert all(ms <= 200 for ms in segments) and sum(segments[1:]) == pytest.approx(plan.duration * 1000, abs=1)
    assert link.sent[-1][1] == servo.joints_to_pulses(MODEL, plan.goal)
    # Each segment's average speed stays within the base's limit (the firmware interpolates linearly).
    base = np.array([p[0] for _, p, _ in link.sent], dtype=float)
    speed = np.abs(np.diff(base)) / np.array(segments[1:]) * 1000 / 10.0  # deg/s at 10 us/deg
    assert np.all(speed <= LIMITS.speed[0] + 0.5)


async def test_loop_steps_repeat_until_stopped():
    wps = [actions.Waypoint("a", (10.0, 90.0, -90.0, 0.0, 0.0, 30.0)),
           actions.Waypoint("b", (-10.0, 90.0, -90.0, 0.0, 0.0, 30.0))]
    plan = actions.play_sequence(MODEL, LIMITS, HOME, "ab", wps, loops=None)
    one_pass = sum(s.trajectory.duration for s in plan.loop_steps)
    link = RecordingLink()
    ex = Executor(link, MODEL)
    passes = set()

    def on_progress(p: Progress) -> None:
        passes.add(p.loop)
        if p.loop == 3:
            ex.stop()

    assert await ex.run(plan, on_progress) is False
    assert passes == {0, 1, 2, 3}
    assert one_pass > 0.2
