"""Sequences, recording and pick-and-place by voice, through the engine on the real simulated arm.

Every command goes in as text the way the recognizer hands over a final result (``submit_text`` /
``execute``), so the grammar, the engine, the planner, the executor, the real ArmLink and the firmware's
own core in armsim all take part. "Reached the wire" is the `frame` events (every setpoint handed to the
link) and, at the end, the board's own STATUS.
"""

from __future__ import annotations

import asyncio
import tomllib

import numpy as np
import pytest

from console.arm import kinematics, safety, servo
from console.arm.poses import SequenceStep
from console.config import Config
from tests.fixtures.engine import board_pulses, board_status, engine_config, last_write_at

pytestmark = pytest.mark.timeout(90)


def _wire(engine, joints) -> dict[str, int]:
    return servo.pulses_by_joint(engine.model, servo.joints_to_pulses(engine.model, list(joints)))


def _visits(frames: list[dict[str, int]], targets: list[dict[str, int]], tol_us: int = 1) -> list[int]:
    """Frame indices where the stream reached each target in turn (it must reach them in this order)."""
    found, start = [], 0
    for target in targets:
        for i in range(start, len(frames)):
            if all(abs(frames[i][k] - v) <= tol_us for k, v in target.items()):
                found.append(i)
                start = i + 1
                break
        else:
            raise AssertionError(f"the wire never reached {target} after frame {start}")
    return found


async def test_three_jogged_steps_recorded_then_played_twice_visit_the_steps_in_order(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.execute("record sequence two")
    assert engine.state.recording == {"name": "2", "steps": 0, "live": False}
    steps = []
    for joint, delta in (("base", 20.0), ("shoulder", 10.0), ("elbow", -15.0)):
        assert await engine.jog(joint, delta)
        assert await engine.execute("add a step")
        steps.append(engine.state.joints)
    assert engine.state.recording["steps"] == 3
    assert await engine.execute("save the sequence")
    assert engine.state.recording is None
    saved = tomllib.loads(engine.poses.path.read_text())["sequences"]["2"]
    assert [s["joints"] for s in saved] == [pytest.approx(list(q), abs=0.01) for q in steps]

    rec.clear()
    assert await engine.execute("play sequence two twice")
    frames = [e.data["pulses_us"] for e in rec.of("frame")]
    targets = [_wire(engine, q) for q in steps]
    _visits(frames, targets * 2)
    labels = [e.data["label"] for e in rec.of("progress")]
    assert labels[0].startswith("pass 1/2: step 1/3") and labels[-1].startswith("pass 2/2: step 3/3")
    assert [e.data["step"] for e in rec.of("progress")] == sorted(e.data["step"] for e in rec.of("progress"))
    board = servo.pulses_by_joint(engine.model, await board_pulses(engine))
    assert all(abs(board[k] - v) <= 1 for k, v in targets[-1].items())  # the firmware ends on step 3


async def test_live_recording_turns_each_jog_into_one_step(make_engine) -> None:
    engine, rec = await make_engine()
    start = engine.state.joints
    assert await engine.execute("record sequence demo live")
    assert engine.state.recording == {"name": "demo", "steps": 1, "live": True}  # where the arm is now
    # a held key: several presses that join one streamed jog
    presses = [engine.jog("base", 8.0)]
    for _ in range(2):
        await rec.wait_for(lambda e: e.type == "frame", since=len(rec.events))
        presses.append(engine.jog("base", 8.0))
    assert all([await p for p in presses])
    assert await engine.jog("shoulder", 12.0)
    assert engine.state.recording["steps"] == 3
    assert await engine.execute("finish recording")
    steps = engine.poses.get_sequence("demo")
    assert len(steps) == 3
    assert steps[0].joints == pytest.approx(start, abs=0.01)
    assert steps[1].joints[0] == pytest.approx(start[0] + 24.0, abs=0.05)
    assert steps[2].joints[1] == pytest.approx(start[1] + 12.0, abs=0.05)
    events = [e.data["action"] for e in rec.of("recording")]
    assert events == ["live", "stop"]


async def test_recording_refusals_lose_nothing(make_engine) -> None:
    engine, rec = await make_engine()
    assert not await engine.execute("add a step")
    assert "not recording" in rec.last("rejected").data["reason"]
    assert await engine.execute("record sequence three")
    assert not await engine.execute("save the sequence")  # no steps yet: refused, the recording stays open
    assert "no steps" in rec.last("rejected").data["reason"]
    assert not await engine.execute("record sequence four")
    assert "already recording '3'" in rec.last("rejected").data["reason"]
    assert engine.state.recording == {"name": "3", "steps": 0, "live": False}
    assert engine.record_step() and engine.stop_recording()  # the keyboard's way
    assert len(engine.poses.get_sequence("3")) == 1
    assert engine.start_recording("scratch") and engine.cancel_recording()
    assert engine.state.recording is None
    assert "scratch" not in engine.poses.sequence_names()


async def test_loop_until_stopped_plays_on_until_stop(make_engine) -> None:
    engine, rec = await make_engine()
    home = np.array(engine.state.joints)
    left, right = home.copy(), home.copy()
    left[0] += 15.0
    right[0] -= 15.0
    engine.poses.save_sequence("5", [SequenceStep(joints=tuple(left)), SequenceStep(joints=tuple(right))])
    playing = engine.submit_text("loop sequence five forever", source="voice")
    asked = await rec.wait_for(lambda e: e.type == "confirm", timeout=10)
    assert "until you say stop" in asked.data["reason"] and not engine.state.moving, "it asks before it starts"
    assert await engine.submit_text("yes", source="voice")
    await rec.wait_for(lambda e: e.type == "progress" and e.data.get("loop", 0) >= 2, timeout=30)
    assert engine.state.moving
    engine.submit_text("stop", source="voice")
    assert await playing is True  # a stop is how "until stopped" ends
    stopped = rec.last("stopped")
    assert stopped is not None and not engine.state.moving
    await board_status(engine)  # the barrier: everything asked for is on the board, and it stands still
    assert last_write_at(engine) <= stopped.t  # not one setpoint written after the stop
    assert not [e for e in rec.of("rejected") if e.data["text"] == "loop sequence five forever"]
    assert await engine.execute("open the gripper")  # not latched: the next command runs


async def test_pick_from_one_saved_pose_and_place_at_another_runs_its_labelled_steps(make_engine) -> None:
    engine, rec = await make_engine()
    model = engine.model
    grip = engine.state.joints[5]
    for name, xyz in (("1", (180.0, -40.0, 30.0)), ("2", (140.0, 110.0, 30.0))):
        q = kinematics.inverse(model, *xyz, -70.0)  # steep, and reachable 50 mm above too
        engine.poses.save(name, [*map(float, q), grip])
    assert await engine.execute("pick from pose one and place at pose two")
    plan = rec.last("plan").data
    assert plan["description"] == "moving it from pose 1 to pose 2"
    ran = list(dict.fromkeys(e.data["label"] for e in rec.of("progress")))
    assert ran == plan["steps"]
    assert [label.split(":")[0] for label in ran].count("pick") >= 5
    assert any(label == "place: open gripper" for label in ran)
    assert not engine.state.holding  # placed
    tip = kinematics.forward(model, engine.state.joints)
    assert (tip.x, tip.y) == pytest.approx((140.0, 110.0), abs=1.0)


async def test_a_sequence_with_an_unsafe_step_is_refused_before_the_first_frame(make_engine, tmp_path) -> None:
    unsafe = [0.0, -60.0, -60.0, 0.0, 0.0, 5.0]
    engine, rec = await make_engine()
    assert safety.check_joints(engine.model, unsafe)  # below the table
    path = engine.poses.path
    path.write_text('version = 1\n[poses]\n[sequences]\n"4" = [ { joints = [20, 0, 0, 0, 0, 5] },'
                    f' {{ joints = {unsafe} }} ]\n')
    rec.clear()
    assert not await engine.execute("play sequence four")
    assert rec.of("frame") == []
    assert rec.last("rejected").data["text"] == "play sequence four"


async def test_move_to_pointing_down_sets_the_pitch(make_engine) -> None:
    engine, _ = await make_engine()
    assert await engine.execute("move to x 150 y 0 z 40 pointing down")
    tip = engine.state.tip
    assert (tip.x, tip.y, tip.z, tip.pitch) == pytest.approx((150.0, 0.0, 40.0, -90.0), abs=0.5)


async def test_the_configured_pick_spot_is_where_pick_goes(make_engine, tmp_path) -> None:
    config: Config = engine_config(tmp_path)
    config.actions.pick_xyz = [160.0, 60.0, 25.0]
    engine, rec = await make_engine(config)
    assert await engine.execute("pick it up")
    assert engine.state.holding
    tip = engine.state.tip
    assert (tip.x, tip.y, tip.z) == pytest.approx((160.0, 60.0, 75.0), abs=1.0)  # lifted above the spot
