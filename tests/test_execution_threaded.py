"""The executor on the link's streamer thread: the real ArmLink on the simulated arm.

Every motion goes through ``link.stream`` (timed by a thread, written straight to the wire): each pass of a
plan, and a held jog key's tracker. Contract: every setpoint out, the arm reaches the goal (a stop mid-plan
is tests/test_execution_sim.py's), nothing moves on an unsafe plan; plus the reason for the thread: a blocked
loop does not hold frames back. A loop-timed ticker runs under the same block as a contrast, which shows the
test can tell the difference.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from console.arm import actions, motion, servo
from console.arm.jog import JogTracker
from console.arm.model import ArmModel
from console.arm.plan import Plan, PlanStep
from console.execution import Executor, Progress, UnsafePlan
from console.link.serial_link import ArmLink
from tests.helpers import wait_until_async
from tests.link_helpers import frames_pass, running_link, status_when, trace_shows
from tests.test_execution_sim import assert_trace_within_limits, power_up_at_home, trace

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

MODEL = ArmModel.lynx6()
LIMITS = motion.MotionLimits(speed_scale=1.0)
FRAME_S = 0.02


def max_gap_while(send_times: list[float], start: float, end: float) -> float:
    """The longest interval between two sends around [start, end] (one frame either side)."""
    sent = np.array(send_times)
    around = sent[(sent > start - FRAME_S) & (sent < end + FRAME_S)]
    edges = np.concatenate([[start], around, [end]]) if len(around) else np.array([start, end])
    return float(np.max(np.diff(np.sort(edges))))


async def loop_ticks(until: asyncio.Future) -> list[float]:
    """A sender timed on the event loop (what every motion was before the streamer): its tick times."""
    loop = asyncio.get_running_loop()
    ticks, deadline = [], loop.time()
    while not until.done():
        deadline += FRAME_S
        await asyncio.sleep(max(0.0, deadline - loop.time()))
        ticks.append(time.monotonic())
    return ticks


async def run_with_blocked_loop(ex: Executor, motion, block_s: float = 0.08) -> tuple[float, float, list[float]]:
    """Run ``motion`` (a coroutine of ``ex``); block the loop for ``block_s`` once it is well under way, as a
    long Textual render would. Returns the block's start and end, and a loop-timed ticker's ticks meanwhile."""
    task = asyncio.ensure_future(motion)
    ticker = asyncio.create_task(loop_ticks(task))
    await wait_until_async(lambda: ex.frames_sent >= 20, 20, "0.4 s of the motion on the wire")
    start = time.monotonic()
    time.sleep(block_s)  # the loop is frozen
    end = time.monotonic()
    assert await task is True
    return start, end, await ticker


async def assert_a_blocked_loop_does_not_reach_the_wire(ex: Executor, motion) -> None:
    start, end, ticks = await run_with_blocked_loop(ex, motion)
    assert max_gap_while(ex.send_times, start, end) < 3 * FRAME_S  # blocked for four frames
    assert max_gap_while(ticks, start, end) >= end - start - 0.005  # the block shows on the loop


def test_slow_links_stream_timed_segments():
    assert Executor(ArmLink("loop://", 115200), MODEL).streaming
    assert Executor(ArmLink("loop://", 115200, board="ssc32"), MODEL).streaming
    assert not Executor(ArmLink("loop://", 9600), MODEL).streaming  # 9600 baud: timed segments


async def test_a_plan_streams_every_setpoint_and_reaches_its_goal(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path) as link:
        ex = Executor(link, MODEL)
        skip = await power_up_at_home(link, arm)
        plan = actions.nod(MODEL, LIMITS, np.array(MODEL.home))
        progress: list[Progress] = []
        expected = 1 + sum(len(s.trajectory) - 1 for s in plan.steps)
        assert await ex.run(plan, progress.append) is True
        assert ex.frames_sent == expected and len(ex.send_times) == expected
        np.testing.assert_allclose(ex.last_joints, plan.goal)
        await link.wait_idle()
        status = await status_when(link)
        goal = servo.joints_to_pulses(MODEL, plan.goal)
        assert list(status.pulses) == goal and link.wire_pulses == goal
        frames, pulses = trace(await trace_shows(arm, status.pulses), skip)
    fractions = [p.fraction for p in progress]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    assert {p.step_index for p in progress} == set(range(len(plan.steps)))  # every step reported
    assert len(frames) > expected / 2
    assert_trace_within_limits(frames, pulses)


@pytest.mark.timing  # the passes join within a few frames of wall-clock time
async def test_a_looping_plan_runs_pass_after_pass_until_stopped(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        ex = Executor(link, MODEL)
        await power_up_at_home(link, arm)
        wps = [actions.Waypoint("a", (10.0, 90.0, -90.0, 0.0, 0.0, 30.0)),
               actions.Waypoint("b", (-10.0, 90.0, -90.0, 0.0, 0.0, 30.0))]
        plan = actions.play_sequence(MODEL, LIMITS, MODEL.home, "ab", wps, loops=None)
        passes: set[int] = set()

        def on_progress(p: Progress) -> None:
            passes.add(p.loop)
            if p.loop == 3:
                ex.stop()

        assert await ex.run(plan, on_progress) is False
        assert passes == {0, 1, 2, 3}
        # The passes joined without a pause: no interval between two sends longer than a few frames.
        assert np.max(np.diff(ex.send_times)) < 4 * FRAME_S


@pytest.mark.timing  # gaps between sends, in wall-clock time
async def test_a_blocked_loop_does_not_delay_plan_frames(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        ex = Executor(link, MODEL)
        plan = actions.turn(MODEL, LIMITS, np.array(MODEL.home), "left", 40)
        await assert_a_blocked_loop_does_not_reach_the_wire(ex, ex.run(plan))


@pytest.mark.timing  # gaps between sends, in wall-clock time
async def test_a_held_jog_streams_on_the_thread_and_arrives_exactly(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        ex = Executor(link, MODEL)
        home = np.array(MODEL.home)
        goal = home + [60, 0, 0, 0, 0, 0]
        tracker = JogTracker(MODEL, home, goal, LIMITS.speed, LIMITS.accel, FRAME_S)
        await assert_a_blocked_loop_does_not_reach_the_wire(ex, ex.follow(tracker))
        np.testing.assert_allclose(ex.last_joints, goal)
        await link.wait_idle()
        status = await status_when(link)
        assert list(status.pulses) == servo.joints_to_pulses(MODEL, goal)


async def test_a_held_jog_follows_a_new_target_and_stops_within_a_frame(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        ex = Executor(link, MODEL)
        home = np.array(MODEL.home)
        # The first target is a few tenths of a second away, so a loop late to retarget on a busy machine
        # still finds the jog under way; passing it shows the new target was picked up.
        tracker = JogTracker(MODEL, home, home + [15, 0, 0, 0, 0, 0], LIMITS.speed, LIMITS.accel, FRAME_S)
        task = asyncio.create_task(ex.follow(tracker))
        await wait_until_async(lambda: ex.frames_sent >= 1, 10, "the jog's first frame")
        tracker.retarget(home + [60, 0, 0, 0, 0, 0])  # the next press of a held key
        await wait_until_async(lambda: task.done() or ex.last_joints[0] >= home[0] + 25, 10,
                               "the jog heading for its new target")
        assert not task.done(), "the jog ended at its first target: the new one was not picked up"
        ex.stop()
        stopped_at = time.monotonic()
        assert await task is False
        assert ex.send_times[-1] <= stopped_at  # nothing after stop()
        assert ex.last_joints[0] < home[0] + 60  # stopped on the way, not at the end


async def test_an_unsafe_plan_sends_nothing_on_the_threaded_path(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        ex = Executor(link, MODEL)
        await power_up_at_home(link, arm)
        before = await status_when(link)
        home = np.array(MODEL.home)
        dive = home.copy()
        dive[1:4] = (79.0, -138.0, -25.0)
        bad = Plan([PlanStep("dive", motion.Trajectory(np.arange(50) * 0.02, np.linspace(home, dive, 50)))],
                   "dive")
        wire = list(link.wire_pulses)
        with pytest.raises(UnsafePlan):
            await ex.run(bad)
        after = await frames_pass(link, 10, since=before)  # 200 ms of the board's clock, for a frame to leak
        assert ex.frames_sent == 0 and after.pulses == before.pulses
        assert link.wire_pulses == wire  # not one setpoint was written
