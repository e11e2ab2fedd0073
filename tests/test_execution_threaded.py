"""The executor on the link's streamer thread: the real ArmLink (no tap) on the simulated arm.

Handed the ArmLink itself, the executor sends each pass of a plan through ``link.stream`` (timed by a thread,
written straight to the wire) instead of timing setpoints on the event loop. Same contract as the loop path
(tests/test_execution_sim.py): every setpoint out, the arm reaches the goal, stop within a frame, nothing
moves on an unsafe plan; plus the reason for it: a blocked loop does not hold frames back. The loop path is
run under the same block as a contrast, which shows the test can tell the difference.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from console.arm import actions, motion, servo
from console.arm.actions import Plan, PlanStep
from console.arm.model import ArmModel
from console.execution import Executor, Progress, UnsafePlan
from console.link.serial_link import ArmLink
from tests.helpers import wait_until_async
from tests.link_helpers import frames_pass, running_link, status_when, trace_shows
from tests.test_execution_sim import MAX_STEP_US, Tap, assert_trace_within_limits, power_up_at_home, trace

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


async def run_with_blocked_loop(ex: Executor, plan: Plan, block_s: float = 0.08) -> tuple[float, float]:
    task = asyncio.create_task(ex.run(plan))
    await wait_until_async(lambda: ex.frames_sent >= 20, 20, "0.4 s of the plan on the wire")
    start = time.monotonic()
    time.sleep(block_s)  # the loop is frozen, as during a long Textual render
    end = time.monotonic()
    assert await task is True
    return start, end


def test_the_executor_streams_on_the_thread_only_with_the_real_link():
    link = ArmLink("loop://", 115200)
    assert Executor(link, MODEL).threaded
    assert not Executor(Tap(link), MODEL).threaded  # a tapping wrapper keeps every frame on the loop
    assert not Executor(ArmLink("loop://", 115200, board="ssc32"), MODEL).threaded
    assert not Executor(ArmLink("loop://", 9600), MODEL).threaded  # slow link: timed segments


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


async def test_stop_halts_a_threaded_plan_within_one_frame(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        ex = Executor(link, MODEL)
        await power_up_at_home(link, arm)
        plan = actions.dance(MODEL, LIMITS, np.array(MODEL.home))
        task = asyncio.create_task(ex.run(plan))
        await wait_until_async(lambda: ex.frames_sent >= 50, 20, "1 s of the dance on the wire")
        ex.stop()
        stopped_at = time.monotonic()
        assert await task is False
        assert ex.send_times and ex.send_times[-1] <= stopped_at  # nothing after stop()
        await link.wait_idle()
        held = await link.request_status()
        later = await frames_pass(link, 15, since=held)  # 300 ms of the board's clock
        assert not later.moving and later.pulses == held.pulses
        last = np.array(servo.joints_to_pulses(MODEL, ex.last_joints), dtype=float)
        assert np.all(np.abs(np.array(held.pulses) - last) <= 3 * MAX_STEP_US)
        assert ex.frames_sent < plan.duration / FRAME_S / 2  # stopped mid-motion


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
async def test_a_blocked_loop_does_not_delay_threaded_frames_but_does_delay_the_loop_path(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        home = np.array(MODEL.home)
        threaded = Executor(link, MODEL)
        start, end = await run_with_blocked_loop(threaded, actions.turn(MODEL, LIMITS, home, "left", 40))
        assert max_gap_while(threaded.send_times, start, end) < 3 * FRAME_S  # blocked for four frames
        await link.wait_idle()
        q = threaded.last_joints
        on_loop = Executor(Tap(link), MODEL)
        start, end = await run_with_blocked_loop(on_loop, actions.turn(MODEL, LIMITS, q, "right", 40))
        assert max_gap_while(on_loop.send_times, start, end) >= end - start - 0.005  # the block shows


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
