"""The arm does only what the board accepted, and no faster than its limits (issue 11), end to end.

The real engine on the real simulated arm (the firmware's C core behind a pty): the console sends the
firmware its per-channel slew ceiling at every connect (SLEW_CFG, from the configured joint top speeds), so a
setpoint that asks for a jump (a backlog replayed after a stall would) is spread over frames by the firmware
itself. What reached the servo is read from armsim's own pulse trace.
"""

from __future__ import annotations

import numpy as np
import pytest

from console.arm import servo
from tests.helpers import wait_until_async

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]


def base_steps(engine, lines: list[str], start: int) -> np.ndarray:
    """Per-frame change of the base channel's pulse in armsim's trace lines (which list only the frames where
    an output changed), from ``start`` us on."""
    channel = engine.model.joint("base").channel
    frames, pulses = [], []
    for line in lines:
        frame, values = line.split()
        frames.append(int(frame.split("=")[1]))
        pulses.append(int(values.split("=")[1].split(",")[channel]))
    frames, pulses = np.array(frames), np.array(pulses)
    every = np.arange(frames[0], frames[-1] + 1)
    held = pulses[np.searchsorted(frames, every, side="right") - 1]
    return np.abs(np.diff(np.concatenate([[start], held])))


async def test_the_firmware_limits_a_jump_to_the_joints_top_speed(make_engine) -> None:
    engine, _ = await make_engine()
    slew = engine.link.slew_us_per_frame
    base = engine.model.joint("base")
    assert slew is not None and slew[base.channel] == 30  # 120 deg/s x 10 us/deg x 20 ms x 1.25 margin
    pulses = servo.joints_to_pulses(engine.model, engine.state.joints)
    start = list(pulses)
    pulses[base.channel] += 600
    before = len(engine.sim_arm.debug_lines)
    engine.link.send_targets(pulses, 0)  # "be there now": what a flushed backlog would ask
    await wait_until_async(lambda: engine.sim_arm.last_pulses() == pulses, 10, "the board to reach the jump")
    lines = [line for line in list(engine.sim_arm.debug_lines)[before:] if line.startswith("frame=")]
    steps = base_steps(engine, lines, start[base.channel])
    assert steps.sum() == 600  # the whole jump, frame by frame
    assert steps.max() <= slew[base.channel], f"a frame moved the base {steps.max()} us"
    assert np.count_nonzero(steps) >= 600 // slew[base.channel]  # 20 frames or more, never at once
