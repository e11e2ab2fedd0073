"""Actions on the simulated arm: the real firmware core (firmware/build/armsim) behind a pty, the real ArmLink.

What reached the servos is read from armsim's ``--debug`` trace (the pulse of every channel at every 20 ms
servo frame where something changed) and from the board's STATUS reply. Nothing here is mocked; the only
wrapper keeps the real link's stream handles, to read which setpoints its streamer thread wrote.
"""

from __future__ import annotations

import asyncio
import re
import time

import numpy as np
import pytest

from console.arm import actions, motion, planner, servo
from console.arm.model import ArmModel
from console.arm.plan import Plan, PlanStep
from console.execution import LEAD_FRAMES, Executor, UnsafePlan
from console.intent import Intent, Rejection
from console.link import protocol
from console.link.serial_link import ArmLink
from tests.helpers import wait_until_async
from tests.link_helpers import frames_pass, running_link, status_when, trace_shows, unread_setpoints

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

MODEL = ArmModel.lynx6()
LIMITS = motion.MotionLimits(speed_scale=1.0)
US_PER_DEG = np.array([j.servo.us_per_deg for j in MODEL.joints])
#: A channel's pulse change in one servo frame at the speed limit, plus 1 us of rounding on our side and 1 us
#: in the firmware's interpolation. The setpoints handed to the link obey it exactly.
MAX_STEP_US = LIMITS.speed * US_PER_DEG * 0.02 + 2.0
#: The firmware's own ceiling per channel and servo frame, sent at connect as the engine sends it (SLEW_CFG
#: from the configured top speeds). Two setpoints can land in one servo frame (two unsynchronised clocks, and
#: armsim descheduled on a loaded machine receives a burst): the firmware spreads such a burst over the next
#: frames, so no frame on the servo output ever moves a channel more than this, whatever the host's timing.
def _channel_slew_limits() -> tuple[int, ...]:
    us_per_deg, deg_s = [1.0] * 6, [1.0] * 6
    for spec, speed in zip(MODEL.joints, LIMITS.max_speed_deg_s):
        us_per_deg[spec.channel], deg_s[spec.channel] = spec.servo.us_per_deg, float(speed)
    return protocol.slew_us_per_frame(us_per_deg, deg_s)


SLEW_US = _channel_slew_limits()
#: Over WINDOW frames the speed limit holds to within the lag's swing of LEAD_FRAMES samples.
WINDOW = 10
WINDOW_FACTOR = 1.0 + LEAD_FRAMES / WINDOW


class Tap:
    """The real link, keeping the handle of every stream it runs: their ``sent`` lists are the setpoints
    the streamer thread wrote, final once a stream was cancelled (cancel waits for a write in progress)."""

    def __init__(self, link: ArmLink) -> None:
        self.link = link
        self.handles: list = []
        self.baud = link.baud

    def stream(self, source, frame_s, on_frame=None, *, start_at=None):
        handle = self.link.stream(source, frame_s, on_frame, start_at=start_at)
        self.handles.append(handle)
        return handle

    @property
    def sent(self) -> list[list[int]]:
        return [list(setpoint.pulses) for handle in self.handles for setpoint in handle.sent]

    def stop(self):
        self.link.stop()


async def power_up_at_home(link: ArmLink, arm) -> int:
    """armsim starts with its outputs off (0 us); like the engine, command the home pose once.

    Returns the number of trace lines once the trace shows it (with debug=True): the lines after it belong
    to the test.
    """
    home = servo.joints_to_pulses(MODEL, MODEL.home)
    link.send_targets(home, 0)
    await link.wait_idle()
    status = await status_when(link)
    assert list(status.pulses) == home
    return len(await trace_shows(arm, home)) if arm.debug else 0


def trace(lines: list[str], skip: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(frame numbers (N,), pulses (N, 6) by channel) from armsim's debug lines, after the first ``skip``."""
    frames, pulses = [], []
    for line in lines[skip:]:
        m = re.match(r"frame=(\d+) pulses=([\d,]+)", line)
        if m:
            frames.append(int(m.group(1)))
            pulses.append([int(v) for v in m.group(2).split(",")])
    return np.array(frames), np.array(pulses, dtype=float).reshape(-1, 6)


def by_joint(pulses_by_channel: np.ndarray) -> np.ndarray:
    """Channel-indexed pulses -> joint order (the default map is the identity; keep it honest anyway)."""
    return pulses_by_channel[..., [j.channel for j in MODEL.joints]]


def assert_trace_within_limits(frames: np.ndarray, pulses: np.ndarray) -> None:
    joints = by_joint(pulses)
    angles = np.array([[servo.pulse_to_angle(j.servo, p) for j, p in zip(MODEL.joints, row)] for row in joints])
    assert np.all(angles >= np.array(MODEL.min_deg) - 0.1), "a pulse below a joint limit reached the servo"
    assert np.all(angles <= np.array(MODEL.max_deg) + 0.1), "a pulse beyond a joint limit reached the servo"
    if len(frames) > 1:
        # The trace lists only frames where a pulse changed: fill in the frames between (nothing moved).
        every = np.arange(frames[0], frames[-1] + 1)
        held = joints[np.searchsorted(frames, every, side="right") - 1]
        per_frame = np.max(np.abs(np.diff(held, axis=0)), axis=0)
        ceiling = by_joint(np.array(SLEW_US, dtype=float))
        assert np.all(per_frame <= ceiling), f"a servo jumped in one frame: {per_frame} us > {ceiling}"
        if len(held) > WINDOW:
            windowed = np.max(np.abs(held[WINDOW:] - held[:-WINDOW]) / (WINDOW * MAX_STEP_US), axis=0)
            assert np.all(windowed <= WINDOW_FACTOR), f"a servo moved faster than its limit: {windowed}"


def assert_setpoints_within_limits(sent: list[list[int]]) -> None:
    pulses = by_joint(np.array(sent, dtype=float))
    assert np.all(np.abs(np.diff(pulses, axis=0)) <= MAX_STEP_US), "a setpoint broke a speed limit"


async def test_every_action_reaches_the_wire_within_limits(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path, slew_us_per_frame=SLEW_US) as link:
        tap = Tap(link)
        ex = Executor(tap, MODEL)
        skip = await power_up_at_home(link, arm)
        joints = np.array(MODEL.home)
        spot = actions.Spot(actions.DEFAULT_PICK_XYZ)
        place = actions.Spot(actions.DEFAULT_PLACE_XYZ)
        builders = [
            ("turn", lambda q: actions.turn(MODEL, LIMITS, q, "left", 40)),
            ("nod", lambda q: actions.nod(MODEL, LIMITS, q)),
            ("pick", lambda q: actions.pick_plan(MODEL, LIMITS, q, spot)),
            ("place", lambda q: actions.place_plan(MODEL, LIMITS, q, place)),
            ("grip", lambda q: actions.grip(MODEL, LIMITS, q)),
            ("release", lambda q: actions.release(MODEL, LIMITS, q)),
            ("wave", lambda q: actions.wave(MODEL, LIMITS, q, times=1)),
            ("dance", lambda q: actions.dance(MODEL, LIMITS, q)),
            ("park", lambda q: actions.park(MODEL, LIMITS, q)),
            ("home", lambda q: actions.home(MODEL, LIMITS, q)),
        ]
        for name, build in builders:
            plan = build(joints)
            before = len(tap.sent)
            assert await ex.run(plan) is True, name
            await link.wait_idle()
            status = await status_when(link)
            goal = servo.joints_to_pulses(MODEL, plan.goal)
            assert list(status.pulses) == goal, name  # the arm got exactly where the plan ends
            assert tap.sent[-1] == goal
            assert len(tap.sent) - before >= plan.duration / 0.02 - len(plan.steps), name  # streamed, not jumped
            joints = np.array(plan.goal)
        frames, pulses = trace(await trace_shows(arm, status.pulses), skip)
    assert len(frames) > 500
    assert_setpoints_within_limits(tap.sent)
    assert_trace_within_limits(frames, pulses)


async def test_a_turn_progresses_monotonically_on_the_wire(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path, slew_us_per_frame=SLEW_US) as link:
        ex = Executor(Tap(link), MODEL)
        skip = await power_up_at_home(link, arm)
        plan = actions.turn(MODEL, LIMITS, np.array(MODEL.home), "right", 60)
        assert await ex.run(plan)
        await link.wait_idle()
        status = await status_when(link)
        frames, pulses = trace(await trace_shows(arm, status.pulses), skip)
    base = by_joint(pulses)[:, 0]
    assert len(base) > 20
    assert np.all(np.diff(base) * np.sign(base[-1] - base[0]) >= 0)  # never backwards
    assert base[-1] == servo.joints_to_pulses(MODEL, plan.goal)[MODEL.joint("base").channel]
    others = by_joint(pulses)[:, 1:]
    assert np.all(others == others[0])  # only the base moved
    assert_trace_within_limits(frames, pulses)


async def test_stop_halts_the_arm_within_one_frame(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path, slew_us_per_frame=SLEW_US) as link:
        tap = Tap(link)
        ex = Executor(tap, MODEL)
        await power_up_at_home(link, arm)
        plan = actions.dance(MODEL, LIMITS, np.array(MODEL.home))
        task = asyncio.create_task(ex.run(plan))
        await wait_until_async(lambda: len(tap.sent) >= 75, 20, "1.5 s of the dance on the wire")
        ex.stop()
        stopped_at = time.monotonic()
        sent_at_stop = len(tap.sent)
        assert await task is False
        assert ex.send_times and ex.send_times[-1] <= stopped_at  # nothing written after stop()
        await link.wait_idle()
        held = await link.request_status()
        later = await frames_pass(link, 15, since=held)  # 300 ms of the board's clock
        assert len(tap.sent) == sent_at_stop  # nothing after stop()
        assert not later.moving and later.pulses == held.pulses  # the arm holds still
        # It stopped where it was: within the interpolation lead of a setpoint it applied last. Which one is
        # not known here: the last few written may never have been applied (unread_setpoints); under load the
        # board was once four frames behind the last one written, against the lead's three.
        recent = np.array(tap.sent[-(unread_setpoints(link) + 1):], dtype=float)
        lag = (LEAD_FRAMES + 1) * MAX_STEP_US[[j.channel for j in MODEL.joints]]
        assert np.any(np.all(np.abs(np.array(held.pulses) - recent) <= lag, axis=1)), "held off the path"
        lines_at_hold = await trace_shows(arm, held.pulses)
        await frames_pass(link, 15, since=await link.request_status())
        lines_later = arm.debug_lines()
    assert lines_later == lines_at_hold  # not one pulse changed while holding
    frames, pulses = trace(lines_later)
    np.testing.assert_array_equal(pulses[-1], held.pulses)
    # ... and the dance was well under way: this was a stop in mid-motion, not after the end.
    assert plan.duration > 5.0 and sent_at_stop < plan.duration / 0.02 / 2


async def test_a_plan_leaving_the_workspace_is_rejected_before_the_first_frame(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path, slew_us_per_frame=SLEW_US) as link:
        tap = Tap(link)
        ex = Executor(tap, MODEL)
        skip = await power_up_at_home(link, arm)
        before = await status_when(link)
        home = np.array(MODEL.home)
        # Through the planner: refused with a reason, no plan exists to run.
        context = planner.PlanContext(MODEL, LIMITS, home)
        refusal = planner.plan(Intent("move_to", {"x": 420, "y": 0, "z": 60}), context)
        assert isinstance(refusal, Rejection) and "beyond reach" in refusal.reason
        refusal = planner.plan(Intent("move", {"direction": "down", "mm": 250}), context)
        assert isinstance(refusal, Rejection) and "below the table" in refusal.reason
        # A hand-made plan whose second half dives into the table: the executor's last check refuses it.
        dive = home.copy()
        dive[1:4] = (79.0, -138.0, -25.0)
        samples = np.linspace(home, dive, 50)
        bad = Plan([PlanStep("dive", motion.Trajectory(np.arange(50) * 0.02, samples))], "dive")
        with pytest.raises(UnsafePlan):
            await ex.run(bad)
        after = await frames_pass(link, 10, since=before)  # 200 ms of the board's clock, for a frame to leak
        frames, _ = trace(arm.debug_lines(), skip)
    assert tap.sent == []
    assert after.pulses == before.pulses
    assert len(frames) == 0  # not one pulse changed
