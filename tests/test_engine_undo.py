"""Undo (issue 13, section 3): back to the pose before the last motion, by a checked plan, on the simulated
arm (the firmware's C core on a pty); the board's own pulses are the proof."""

from __future__ import annotations

import numpy as np
import pytest

from console.arm.undo import UNDO_DEPTH, MotionHistory
from tests.fixtures.engine import board_pulses

pytestmark = pytest.mark.timeout(120)


def joints(engine) -> np.ndarray:
    return np.array(engine.state.joints)


async def test_undo_goes_back_one_motion_at_a_time_and_then_says_there_is_nothing(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.execute("open the gripper")  # the board drives every servo from here on
    start = joints(engine)
    at_start = await board_pulses(engine)
    assert await engine.execute("turn left twenty degrees")
    after_turn = joints(engine)
    assert await engine.execute("elbow up ten degrees")
    assert await engine.execute("undo")
    np.testing.assert_allclose(joints(engine), after_turn, atol=0.05)
    assert await engine.execute("go back to where you were")
    np.testing.assert_allclose(joints(engine), start, atol=0.05)
    assert await board_pulses(engine) == at_start, "the board holds the pose it started in"
    assert await engine.execute("undo")  # the gripper's opening
    assert not await engine.execute("undo")
    assert "nothing to undo" in rec.last("rejected").data["reason"]


async def test_a_held_key_is_one_entry_however_many_presses_joined_it(make_engine) -> None:
    engine, rec = await make_engine()
    start = joints(engine)
    presses = [engine.jog("base", 5.0)]
    await rec.wait_for(lambda e: e.type == "frame")  # the key moves: the repeats of one hold join it
    presses += [engine.jog("base", 5.0) for _ in range(3)]
    assert all([await p for p in presses])
    assert joints(engine)[0] == pytest.approx(start[0] + 20.0, abs=0.05)
    assert await engine.undo()
    np.testing.assert_allclose(joints(engine), start, atol=0.05)


async def test_undo_after_a_pick_asks_before_it_opens_the_gripper(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.execute("open the gripper")
    opened = joints(engine)
    assert await engine.execute("pick")
    assert engine.state.holding
    undoing = engine.submit_text("undo", "voice")
    asked = await rec.wait_for(lambda e: e.type == "confirm")
    assert "open the gripper that holds something" in asked.data["reason"]
    assert engine.cancel()
    assert not await undoing and engine.state.holding, "cancelled: still holding, nothing opened"
    since = len(rec.events)
    undoing = engine.submit_text("undo", "voice")
    await rec.wait_for(lambda e: e.type == "confirm", since=since)
    assert engine.confirm()
    assert await undoing
    np.testing.assert_allclose(joints(engine), opened, atol=0.05)
    assert not engine.state.holding


async def test_undo_after_going_to_a_saved_pose(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.execute("turn left thirty degrees")
    engine.save_pose("two")
    assert await engine.execute("go home")
    home = joints(engine)
    assert await engine.execute("elbow up twenty degrees")
    here = joints(engine)
    assert await engine.execute("go to pose two")
    assert not np.allclose(joints(engine), here, atol=0.5)
    assert await engine.execute("undo")
    np.testing.assert_allclose(joints(engine), here, atol=0.05)
    assert await engine.execute("undo")
    np.testing.assert_allclose(joints(engine), home, atol=0.05)


def test_the_history_is_bounded_and_skips_a_start_where_the_last_one_was() -> None:
    history = MotionHistory()
    for i in range(UNDO_DEPTH + 5):
        history.remember([float(i)] * 6, False, f"move {i}")
        history.remember([float(i)] * 6, False, "the same start again")
    assert len(history) == UNDO_DEPTH
    assert history.last().label == f"move {UNDO_DEPTH + 4}"
    history.forget_last()
    assert history.last().label == f"move {UNDO_DEPTH + 3}"
