"""Commands through the engine on the real simulated arm: voice vs keys, confirmation, poses, refusals.

``submit_text(..., source="voice")`` is the very call the recognizer pipeline makes for a final result
(tests/test_engine_voice.py drives that pipeline with real audio); here it lets the tests time a voice
motion exactly.
"""

from __future__ import annotations

import asyncio

import pytest

from tests.helpers import wait_until_async

pytestmark = pytest.mark.timeout(60)


async def test_a_key_jog_overrides_a_voice_motion_in_progress(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.set_speed(20)
    voice = engine.submit_text("turn left 60 degrees", source="voice")
    queued = engine.submit_text("open the gripper", source="voice")
    await rec.wait_for(lambda e: e.type == "frame")
    # min-jerk starts gently: let it get a few degrees in
    await wait_until_async(lambda: engine.state.joints[0] >= 2.0, 20, "the voice motion turned the base 2 degrees")
    shoulder = engine.state.joints[1]

    key = engine.jog("shoulder", 5.0)

    assert await voice is False
    assert await queued is False
    assert await key is True
    reasons = {e.data["text"]: e.data["reason"] for e in rec.of("rejected")}
    assert "overridden by the keyboard" in reasons["open the gripper"]
    assert "interrupted" in reasons["turn left 60 degrees"]
    base = engine.state.joints[0]
    assert 1.0 < base < 30.0  # the voice motion was cut short...
    assert engine.state.joints[1] == pytest.approx(shoulder + 5.0, abs=0.2)  # ...and the key acted
    gripper = engine.model.joint("gripper")
    assert engine.state.joints[5] == pytest.approx(gripper.home_deg, abs=0.1)  # the queued one never ran


async def test_voice_commands_run_in_order_each_after_the_previous_motion(make_engine) -> None:
    engine, rec = await make_engine()
    first = engine.submit_text("open the gripper", source="voice")
    second = engine.submit_text("close the gripper", source="voice")
    assert await first and await second
    plans = rec.of("plan")
    assert [p.data["description"] for p in plans] == ["opening the gripper", "closing the gripper"]
    first_done = max(e.t for e in rec.of("frame") if e.t < plans[1].t)
    assert plans[1].t >= first_done
    assert engine.state.joints[5] == pytest.approx(engine.model.gripper_closed_deg)


async def test_a_large_fast_move_waits_for_yes(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.set_speed(100)
    motion = engine.submit_text("turn left 80 degrees", source="voice")
    ask = await rec.wait_for(lambda e: e.type == "confirm")
    assert "large move" in ask.data["reason"] and ask.data["timeout_s"] > 0
    assert engine.state.pending_confirmation is not None
    assert rec.of("frame") == []  # nothing moves before the answer
    assert await engine.submit_text("yes", source="voice")
    assert await motion is True
    assert engine.state.joints[0] == pytest.approx(80.0)


async def test_cancel_or_silence_refuses_the_move(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.set_speed(100)
    motion = engine.submit_text("turn left 80 degrees")
    await rec.wait_for(lambda e: e.type == "confirm")
    engine.cancel()
    assert await motion is False
    assert rec.last("rejected").data["reason"] == "not confirmed"

    assert rec.last("confirmed").data["answer"] == "no"

    engine.confirm_timeout_s = 0.3
    motion = engine.submit_text("turn left 80 degrees")
    assert await motion is False
    assert rec.last("confirmed").data["answer"] == "timeout"
    assert rec.of("frame") == []
    assert engine.state.pending_confirmation is None


async def test_yes_with_nothing_to_confirm_is_refused(make_engine) -> None:
    engine, rec = await make_engine()
    assert not await engine.submit_text("yes")
    assert "nothing" in rec.last("rejected").data["reason"]


async def test_text_that_is_not_a_command_is_refused_and_nothing_moves(make_engine) -> None:
    engine, rec = await make_engine()
    assert not await engine.submit_text("make me a sandwich")
    rejected = rec.last("rejected")
    assert rejected.data["text"] == "make me a sandwich" and rejected.data["reason"]
    assert rec.of("frame") == [] and rec.of("intent") == []


async def test_typed_emergency_stop_latches(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.submit_text("emergency stop")
    assert engine.state.estopped and rec.last("estop").data["source"] == "keyboard"
    assert not await engine.submit_text("open the gripper")
    assert await engine.submit_text("resume")
    assert not engine.state.estopped
    assert await engine.submit_text("open the gripper")


async def test_cartesian_jog_moves_the_fingertip_in_a_straight_line(make_engine) -> None:
    engine, rec = await make_engine()
    tip = engine.state.tip
    start = (tip.x, tip.y, tip.z)
    assert await engine.jog_cartesian(0.0, 0.0, -20.0)
    end = engine.state.tip
    assert (end.x, end.y, end.z) == pytest.approx((start[0], start[1], start[2] - 20.0), abs=0.6)
    assert end.pitch == pytest.approx(tip.pitch, abs=0.5)


async def test_held_cartesian_key_streams_one_straight_line(make_engine) -> None:
    from console.arm import kinematics, servo

    engine, rec = await make_engine()
    tip = engine.state.tip
    rec.clear()
    presses = []
    for _ in range(8):  # autorepeat every 40 ms, 5 mm a press
        presses.append(engine.jog_cartesian(-5.0, 0.0, 0.0))
        await asyncio.sleep(0.04)  # paces the stimulus: a key's autorepeat
    assert all(await asyncio.gather(*presses))
    assert engine.state.tip.x == pytest.approx(tip.x - 40.0, abs=0.6)
    # Every frame sent lies on the line: y and z held (to the wire's 1 us resolution), x only decreasing.
    xs = []
    for frame in rec.of("frame"):
        joints = servo.pulses_to_joints(engine.model, servo.pulses_by_channel(engine.model, frame.data["pulses_us"]))
        point = kinematics.forward(engine.model, joints)
        assert point.y == pytest.approx(tip.y, abs=1.0) and point.z == pytest.approx(tip.z, abs=1.5)
        xs.append(point.x)
    assert len(xs) > 10 and all(b <= a + 0.5 for a, b in zip(xs, xs[1:]))


async def test_cartesian_jog_out_of_reach_is_refused_before_moving(make_engine) -> None:
    engine, rec = await make_engine()
    assert not await engine.jog_cartesian(500.0, 0.0, 0.0)
    assert "cannot go there" in rec.last("rejected").data["reason"]
    assert rec.of("frame") == []


async def test_save_and_go_to_a_pose_round_trips_through_the_pose_file(make_engine, tmp_path) -> None:
    engine, rec = await make_engine()
    assert await engine.jog("base", 20.0)
    assert await engine.jog("wrist", -15.0)
    saved = engine.state.joints
    assert engine.save_pose("corner")
    assert (tmp_path / "poses.toml").exists()
    assert await engine.home()
    assert engine.state.joints[0] == pytest.approx(engine.model.joint("base").home_deg, abs=0.1)
    assert await engine.goto_pose("corner")
    assert engine.state.joints == pytest.approx(saved, abs=0.1)
    assert not await engine.goto_pose("nowhere")
    assert "nowhere" in rec.last("rejected").data["reason"]


async def test_losing_the_link_during_a_motion_stops_it_with_an_error(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.set_speed(20)
    motion = engine.submit_text("turn left 60 degrees", source="voice")
    await rec.wait_for(lambda e: e.type == "frame")
    engine.sim_arm.kill()  # as if the USB adapter were pulled
    assert await motion is False
    await rec.wait_for(lambda e: e.type == "error" and "link lost" in e.data["message"])
    assert not engine.state.link.up
    assert not await engine.jog("base", 1.0)
    assert "link" in rec.last("rejected").data["reason"]


async def test_a_voice_command_waits_for_a_key_motion_in_progress(make_engine) -> None:
    engine, rec = await make_engine()
    jog = engine.jog("base", 30.0)
    await rec.wait_for(lambda e: e.type == "frame")
    voice = engine.submit_text("open the gripper", source="voice")
    assert await jog is True  # not interrupted: voice never overrides a key
    assert await voice is True
    plan = next(e for e in rec.of("plan") if e.data["description"] == "opening the gripper")
    jog_frames = [e for e in rec.of("frame") if e.t < plan.t]
    assert jog_frames[-1].data["pulses_us"]["base"] == engine.state.pulses_us["base"]  # the jog had arrived
    # No frame of the gripper motion interleaved with the jog's.
    gripper_start = jog_frames[-1].data["pulses_us"]["gripper"]
    assert all(e.data["pulses_us"]["gripper"] == gripper_start for e in jog_frames)
    assert engine.state.joints[0] == pytest.approx(30.0, abs=0.1)
    assert engine.state.joints[5] == pytest.approx(engine.model.gripper_open_deg)


async def test_a_stop_word_in_text_that_is_not_a_command_still_halts(make_engine) -> None:
    engine, rec = await make_engine()
    assert engine.set_speed(20)
    motion = engine.submit_text("turn left 60 degrees", source="voice")
    await rec.wait_for(lambda e: e.type == "frame")
    assert not await engine.submit_text("stop you silly thing", source="keyboard")
    assert await motion is False
    assert rec.last("stopped").data == {"source": "keyboard"}
    refused = {e.data["text"] for e in rec.of("rejected")}
    assert "stop you silly thing" in refused  # and it says it did not understand the rest
    assert len(rec.of("stopped")) == 1
