"""Keyboard motion through the engine to the real simulated arm (firmware/build/armsim on a pty).

These drive the real ArmLink and the firmware's C core: what the engine reports as sent is compared with
what the firmware says it outputs (STATUS and its own debug trace of generated pulses).
"""

from __future__ import annotations

import asyncio
import time

import pytest

from console.arm import safety, servo
from tests.fixtures.engine import board_pulses, last_write_at, state_shows_the_board
from tests.helpers import wait_until_async

pytestmark = pytest.mark.timeout(60)


async def test_jog_reaches_the_firmware_and_state_matches_the_wire(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.state.link.up and engine.state.link.simulated
    start = engine.state.joints

    assert await engine.jog("base", 12.0)

    joints = engine.state.joints
    assert joints[0] == pytest.approx(start[0] + 12.0)
    assert joints[1:] == pytest.approx(start[1:])
    expected = servo.pulses_by_joint(engine.model, servo.joints_to_pulses(engine.model, list(joints)))
    final_state = rec.last("state")
    assert final_state is not None and final_state.data["pulses_us"] == expected
    # The firmware agrees, through its STATUS reply and through its own trace of generated pulses.
    by_channel = servo.pulses_by_channel(engine.model, final_state.data["pulses_us"])
    assert await board_pulses(engine) == by_channel
    # The trace is read from armsim's stderr by a thread of its own, which may be behind the STATUS reply.
    await wait_until_async(lambda: engine.sim_arm.last_pulses() == by_channel, 10, "the trace shows the pose")
    # The move was streamed: many frames, monotonic toward the goal, each one a valid `frame` event.
    frames = [e.data["pulses_us"]["base"] for e in rec.of("frame")]
    assert len(frames) >= 10
    assert frames == sorted(frames)
    assert frames[-1] == expected["base"]


async def test_held_key_accumulates_into_one_streamed_motion(make_engine) -> None:
    engine, rec = await make_engine()
    start = engine.state.joints[2]
    presses = []
    for _ in range(6):  # autorepeat: a press every 40 ms
        presses.append(engine.jog("elbow", -2.0))
        await asyncio.sleep(0.04)  # paces the stimulus: a key's autorepeat
    results = await asyncio.gather(*presses)
    assert all(results)
    assert engine.state.joints[2] == pytest.approx(start - 12.0)
    # One motion: the commanded elbow angle never went back (no restart from rest at every press).
    elbow = [e.data["pulses_us"]["elbow"] for e in rec.of("frame")]
    steps = [b - a for a, b in zip(elbow, elbow[1:])]
    assert all(s <= 0 for s in steps) or all(s >= 0 for s in steps)


async def test_jog_past_a_limit_is_refused_with_a_reason_and_nothing_moves(make_engine) -> None:
    engine, rec = await make_engine()
    spec = engine.model.joint("base")
    frames_before = len(rec.of("frame"))
    assert not await engine.jog("base", spec.max_deg - engine.state.joints[0] + 5.0)
    rejected = rec.last("rejected")
    assert rejected is not None and "limit" in rejected.data["reason"]
    assert len(rec.of("frame")) == frames_before


async def test_emergency_stop_latches_until_resume(make_engine) -> None:
    engine, rec = await make_engine()
    motion = engine.jog("base", 60.0)  # about a second at the default speed
    await rec.wait_for(lambda e: e.type == "frame")
    engine.emergency_stop("keyboard")
    stop_time = time.monotonic()
    assert await motion is False
    assert engine.state.estopped and not engine.state.moving
    assert rec.last("estop").data == {"source": "keyboard"}
    assert last_write_at(engine) <= stop_time  # not one setpoint written after the stop
    stopped_at = engine.state.joints[0]
    assert 0.0 < stopped_at < 60.0

    # Latched: motion from any source is refused with the reason.
    assert not await engine.jog("base", 1.0)
    assert "emergency" in rec.last("rejected").data["reason"]
    assert not await engine.submit_text("open the gripper", source="voice")
    assert "emergency" in rec.last("rejected").data["reason"]
    # After the stop the state is where the firmware holds (its interpolation lags the last setpoint).
    await state_shows_the_board(engine)
    stopped_at = engine.state.joints[0]

    assert engine.resume("keyboard")
    assert await engine.jog("base", 1.0)
    assert engine.state.joints[0] == pytest.approx(stopped_at + 1.0, abs=0.05)


async def test_plain_stop_halts_without_latching(make_engine) -> None:
    engine, rec = await make_engine()
    motion = engine.jog("shoulder", 40.0)
    await rec.wait_for(lambda e: e.type == "frame")
    engine.halt("keyboard")
    assert await motion is False
    assert not engine.state.estopped
    assert rec.last("stopped").data == {"source": "keyboard"}
    assert await engine.jog("shoulder", -1.0)  # accepted at once


async def test_motion_is_refused_while_the_link_is_down_and_works_after_reconnect(make_engine) -> None:
    engine, rec = await make_engine()
    await engine.disconnect()
    assert engine.state.link.state == "disconnected"
    assert not await engine.jog("base", 5.0)
    assert "link" in rec.last("rejected").data["reason"]
    assert not await engine.submit_text("open the gripper")
    assert "link" in rec.last("rejected").data["reason"]

    assert await engine.connect()
    assert engine.state.link.up
    assert await engine.jog("base", 5.0)


async def test_stop_holds_and_limps_when_configured(make_engine, tmp_path) -> None:
    from tests.fixtures.engine import engine_config

    config = engine_config(tmp_path)
    config.link.limp_on_exit = True  # [link] limp_on_exit: outputs off when the console exits
    engine, rec = await make_engine(config)
    sim = engine.sim_arm
    motion = engine.jog("base", 40.0)
    await rec.wait_for(lambda e: e.type == "frame")
    await wait_until_async(lambda: len(rec.of("frame")) >= 15, 20, "0.3 s of frames: well under way")
    assert sim.last_pulses() is not None and all(sim.last_pulses())
    await engine.shutdown()
    assert await motion is False
    assert any(e.type == "stopped" and e.data["source"] == "shutdown" for e in rec.events)
    assert sim.last_pulses() == [0] * 6  # the firmware turned every output off
    assert not sim.running


async def test_stop_without_limp_holds_the_last_pose(make_engine) -> None:
    engine, rec = await make_engine()
    sim = engine.sim_arm
    assert await engine.jog("base", 10.0)
    board = await board_pulses(engine)
    await wait_until_async(lambda: sim.last_pulses() == board, 10, "the firmware's trace reached the board's pulses")
    held = sim.last_pulses()
    assert held is not None and all(held)
    await engine.shutdown()
    assert sim.last_pulses() == held  # the default: hold where it is, outputs stay on


async def test_after_raw_pulse_moves_the_next_motion_starts_where_the_servos_are(make_engine) -> None:
    """Calibration moves servos by pulse width, to their end stops, where the arm may reach below the table
    limit. The joints shown are then the board's pulses read back, and "go home" leaves that pose from
    where it is: its first frame is next to the raw pulses, not a jump from the pose held before."""
    engine, rec = await make_engine()
    model = engine.model
    ends = servo.joints_to_pulses(model, list(model.max_deg))  # every joint at its limit: tip below z_min
    assert safety.check_joints(model, model.max_deg), "the test needs a start outside the safe set"
    for spec in model.joints:
        assert await engine.hold_pulse(spec.name, ends[spec.channel])
    assert engine.state.joints == pytest.approx(model.max_deg, abs=0.1)
    await wait_until_async(lambda: engine.sim_arm.last_pulses() == ends, 10, "the servos at their ends")

    before = len(rec.of("frame"))
    assert await engine.execute("go home"), engine.state.last_rejection
    frames = [servo.pulses_by_channel(model, e.data["pulses_us"]) for e in rec.of("frame")[before:]]
    assert max(abs(a - b) for a, b in zip(frames[0], ends)) <= 30  # one 20 ms frame of a min-jerk start
    home = servo.joints_to_pulses(model, list(model.home))
    assert frames[-1] == home
    await wait_until_async(lambda: engine.sim_arm.last_pulses() == home, 10, "the servos at home")
