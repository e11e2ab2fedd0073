"""Actions as plans: every step checked, steps chained, pick/place geometry, holding, any speed scale."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.arm import actions, kinematics, motion
from console.arm.actions import Spot, Waypoint
from console.arm.kinematics import Rejected
from console.arm.model import ArmModel
from console.arm.plan import Plan

MODEL = ArmModel.lynx6()
HOME = np.array(MODEL.home)
PARK = np.array(MODEL.park)
GRIPPER = 5


def assert_sound(plan: Plan, start: np.ndarray, limits: motion.MotionLimits) -> None:
    """The plan starts at ``start``, its steps join up, and no sample breaks any limit."""
    at = start
    for step in plan.all_steps():
        assert step.label
        np.testing.assert_allclose(step.trajectory.start, at, atol=1e-9, err_msg=step.label)
        assert motion.check_trajectory(MODEL, limits, step.trajectory) == [], step.label
        at = step.trajectory.goal


def every_action(limits, start, holding=False):
    return {
        "home": actions.home(MODEL, limits, start, holding),
        "park": actions.park(MODEL, limits, start, holding),
        "turn": actions.turn(MODEL, limits, start, "left", 30),
        "grip": actions.grip(MODEL, limits, start),
        "release": actions.release(MODEL, limits, start),
        "dance": actions.dance(MODEL, limits, start, holding),
        "wave": actions.wave(MODEL, limits, start, holding),
        "nod": actions.nod(MODEL, limits, start, holding),
        "pick": actions.pick_plan(MODEL, limits, start, Spot(actions.DEFAULT_PICK_XYZ)),
        "place": actions.place_plan(MODEL, limits, start, Spot(actions.DEFAULT_PLACE_XYZ)),
        "pick_and_place": actions.pick_and_place(MODEL, limits, start, Spot(actions.DEFAULT_PICK_XYZ),
                                                 Spot(actions.DEFAULT_PLACE_XYZ)),
    }


@pytest.mark.parametrize("start", [HOME, PARK], ids=["from home", "from park"])
@pytest.mark.parametrize("scale", [0.1, 0.5, 1.0])
def test_every_action_is_sound_from_home_and_park_at_any_speed(start, scale):
    limits = motion.MotionLimits(speed_scale=scale)
    for name, plan in every_action(limits, start).items():
        assert plan.description, name
        assert_sound(plan, start, limits)


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(0.05, 1.0))
def test_dance_is_safe_at_any_speed_scale_and_slower_is_longer(scale):
    limits = motion.MotionLimits(speed_scale=scale)
    plan = actions.dance(MODEL, limits, HOME)
    assert_sound(plan, HOME, limits)
    assert plan.duration >= actions.dance(MODEL, motion.MotionLimits(), HOME).duration - 1e-9
    np.testing.assert_allclose(plan.goal, HOME)  # it ends where it began


def tip_path(plan, label):
    step = next(s for s in plan.steps if s.label == label)
    return kinematics.forward_batch(MODEL, step.trajectory.joints)


def test_pick_approaches_opens_descends_closes_and_lifts():
    limits = motion.MotionLimits()
    spot = Spot((170.0, -40.0, 25.0))
    plan = actions.pick_plan(MODEL, limits, HOME, spot)
    labels = [s.label for s in plan.steps]
    assert labels == ["approach above x 170 y -40 z 25", "open gripper", "descend", "close gripper", "settle",
                      "lift"]
    assert plan.holding_after is True
    descend = tip_path(plan, "descend")
    np.testing.assert_allclose(descend[:, :2], [[170.0, -40.0]] * len(descend), atol=1e-6)  # vertical
    assert np.all(np.diff(descend[:, 2]) <= 1e-9)  # monotone down
    assert descend[0, 2] == pytest.approx(25.0 + actions.APPROACH_MM)
    assert descend[-1, 2] == pytest.approx(25.0)
    lift = tip_path(plan, "lift")
    assert np.all(np.diff(lift[:, 2]) >= -1e-9) and lift[-1, 2] == pytest.approx(75.0)
    gripper = {s.label: s.trajectory.goal[GRIPPER] for s in plan.steps}
    assert gripper["open gripper"] == MODEL.gripper_open_deg
    assert gripper["close gripper"] == MODEL.gripper_closed_deg
    # The gripper is open before the descent starts and stays closed while lifting.
    assert np.all(next(s for s in plan.steps if s.label == "lift").trajectory.joints[:, GRIPPER]
                  == MODEL.gripper_closed_deg)
    assert_sound(plan, HOME, limits)


def test_place_descends_opens_and_retreats():
    limits = motion.MotionLimits()
    start = actions.pick_plan(MODEL, limits, HOME, Spot(actions.DEFAULT_PICK_XYZ)).goal
    plan = actions.place_plan(MODEL, limits, start, Spot((150.0, 120.0, 30.0)))
    assert [s.label for s in plan.steps][1:] == ["descend", "open gripper", "retreat"]
    assert plan.holding_after is False
    assert tip_path(plan, "descend")[-1, 2] == pytest.approx(30.0)
    assert tip_path(plan, "retreat")[-1, 2] == pytest.approx(80.0)
    # Carried closed all the way down.
    assert np.all(plan.steps[1].trajectory.joints[:, GRIPPER] == MODEL.gripper_closed_deg)


def test_pick_and_place_between_two_saved_poses():
    limits = motion.MotionLimits()
    a = np.concatenate((kinematics.inverse(MODEL, 160, 60, 30, -60), [30.0]))
    b = np.concatenate((kinematics.inverse(MODEL, 140, -90, 30, -60), [30.0]))
    plan = actions.pick_and_place(MODEL, limits, HOME, Spot.from_joints(MODEL, a, "a"),
                                  Spot.from_joints(MODEL, b, "b"))
    labels = [s.label for s in plan.steps]
    assert labels[0] == "pick: approach above a" and labels[-1] == "place: retreat"
    assert plan.description == "moving it from a to b"
    assert_sound(plan, HOME, limits)


def test_an_unreachable_pick_is_rejected_before_anything_moves():
    with pytest.raises(Rejected) as info:
        actions.pick_plan(MODEL, motion.MotionLimits(), HOME, Spot((380.0, 0.0, 20.0)))
    assert "can't reach x 380 y 0 z 20 from above" in info.value.message


def test_holding_keeps_the_gripper_closed_through_whole_arm_actions():
    limits = motion.MotionLimits()
    holding = HOME.copy()
    holding[GRIPPER] = MODEL.gripper_closed_deg
    for name in ("home", "park", "dance", "wave", "nod"):
        plan = every_action(limits, holding, holding=True)[name]
        for step in plan.all_steps():
            assert np.all(step.trajectory.joints[:, GRIPPER] == MODEL.gripper_closed_deg), (name, step.label)


def test_sequences_play_a_number_of_times_or_until_stopped():
    limits = motion.MotionLimits()
    wps = [Waypoint("a", (20.0, 90.0, -90.0, 0.0, 0.0, 30.0)),
           Waypoint("b", (-20.0, 100.0, -80.0, 10.0, 0.0, 30.0), pause_s=0.4)]
    twice = actions.play_sequence(MODEL, limits, HOME, "demo", wps, loops=2)
    assert [s.label for s in twice.steps] == [
        "pass 1/2: step 1/2: a", "pass 1/2: step 2/2: b", "pass 1/2: pause at b",
        "pass 2/2: step 1/2: a", "pass 2/2: step 2/2: b", "pass 2/2: pause at b"]
    assert twice.steps[2].trajectory.duration == pytest.approx(0.4)
    assert twice.description == "playing demo 2 times"
    assert_sound(twice, HOME, limits)

    forever = actions.play_sequence(MODEL, limits, HOME, "demo", wps, loops=None)
    assert forever.loop_steps and forever.description == "playing demo until stopped"
    # The loop starts where the first pass ends and ends there again, so it can repeat seamlessly.
    np.testing.assert_allclose(forever.loop_steps[0].trajectory.start, forever.steps[-1].trajectory.goal)
    np.testing.assert_allclose(forever.loop_steps[-1].trajectory.goal, forever.steps[-1].trajectory.goal)
    assert_sound(forever, HOME, limits)


def test_plan_summary_is_json_friendly():
    import json

    summary = actions.wave(MODEL, motion.MotionLimits(), HOME).summary()
    assert json.loads(json.dumps(summary))["steps"][0]["label"] == "raise the hand"


def test_a_move_that_would_sweep_through_the_table_goes_by_way_of_home():
    limits = motion.MotionLimits()
    # Two poses low over the table: far out, reaching; close in, pointing down.
    start = np.concatenate((kinematics.inverse(MODEL, 250, 0, 15, -30), [30.0]))
    goal = np.concatenate((kinematics.inverse(MODEL, 110, 0, 15, -90), [30.0]))
    with pytest.raises(Rejected) as info:  # the straight joint-space line dips into the table
        motion.joint_move(MODEL, limits, start, goal)
    assert info.value.code == "below_table"
    plan = actions.go_to(MODEL, limits, start, goal, "moving to tray")
    assert [s.label for s in plan.steps] == ["moving to tray: lift clear", "moving to tray"]
    np.testing.assert_allclose(plan.steps[0].trajectory.goal, HOME)
    np.testing.assert_allclose(plan.goal, goal)
    assert_sound(plan, start, limits)
