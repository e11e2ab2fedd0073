"""The planner: real sentences through the real intent parser to checked plans or clear refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.arm import kinematics, motion, planner, safety
from console.arm.model import JOINTS, ArmModel
from console.arm.plan import Plan
from console.arm.poses import PoseError, PoseStore
from console.intent import Intent, Rejection
from console.voice import intents

MODEL = ArmModel.lynx6()
HOME = np.array(MODEL.home)
POSE_TWO = [20.0, 60.0, -80.0, -30.0, 10.0, 55.0]


@pytest.fixture
def ctx(tmp_path) -> planner.PlanContext:
    store = PoseStore(tmp_path / "poses.toml", MODEL)
    store.save("2", POSE_TWO)
    return planner.PlanContext(MODEL, motion.MotionLimits(speed_scale=0.5), HOME.copy(), store)


def say(text: str, ctx: planner.PlanContext) -> Plan | Rejection:
    intent = intents.parse(text)
    assert isinstance(intent, Intent), intent
    return planner.plan(intent, ctx)


def assert_plan(result, ctx) -> Plan:
    assert isinstance(result, Plan), result
    at = ctx.current_joints
    for step in result.steps:
        np.testing.assert_allclose(step.trajectory.start, at, atol=1e-9)
        assert motion.check_trajectory(MODEL, ctx.limits, step.trajectory) == []
        at = step.trajectory.goal
    return result


@pytest.mark.parametrize("text, joint, delta", [
    ("turn left 30 degrees", "base", 30.0),
    ("turn the base right", "base", -10.0),
    ("shoulder up", "shoulder", 10.0),
    ("lower the elbow 20 degrees", "elbow", -20.0),
    ("wrist up a bit", "wrist", 5.0),
    ("rotate the wrist clockwise", "wrist_rotate", -10.0),
    ("rotate the wrist counterclockwise 15 degrees", "wrist_rotate", 15.0),
    ("open the gripper 10 degrees", "gripper", 10.0),
    ("close the claw 10 degrees", "gripper", -10.0),
])
def test_jog_sentences_move_one_joint_the_documented_way(ctx, text, joint, delta):
    plan = assert_plan(say(text, ctx), ctx)
    change = plan.goal - HOME
    expected = np.zeros(6)
    expected[JOINTS.index(joint)] = delta
    np.testing.assert_allclose(change, expected, atol=1e-9)


def test_a_jog_past_a_limit_is_refused_not_clipped(ctx):
    result = say("shoulder up 90 degrees", ctx)
    assert isinstance(result, Rejection)
    assert result.reason == "the shoulder can only go 80 more degrees up (limit 170)"
    ctx.current_joints[1] = MODEL.joint("shoulder").max_deg
    assert "already at its limit" in say("shoulder up", ctx).reason


@pytest.mark.parametrize("direction, vector", [
    ("forward", (1, 0, 0)), ("back", (-1, 0, 0)), ("left", (0, 1, 0)), ("right", (0, -1, 0)),
    ("up", (0, 0, 1)), ("down", (0, 0, -1)),
])
def test_move_goes_in_a_straight_line_in_the_arms_frame(ctx, direction, vector):
    ctx.current_joints[0] = 45.0  # the arm faces 45 degrees left: "forward" is along that heading
    start = kinematics.forward(MODEL, ctx.current_joints)
    plan = assert_plan(say(f"move {direction} 30 millimeters", ctx), ctx)
    end = kinematics.forward(MODEL, plan.goal)
    c, s = math.cos(math.radians(45)), math.sin(math.radians(45))
    fx, fy, fz = vector
    expected = np.array([fx * c - fy * s, fx * s + fy * c, fz]) * 30.0
    np.testing.assert_allclose([end.x - start.x, end.y - start.y, end.z - start.z], expected, atol=1e-6)
    assert end.pitch == pytest.approx(start.pitch, abs=1e-6)


def test_move_out_of_reach_says_how_far(ctx):
    result = say("move forward 200 millimeters", ctx)
    assert isinstance(result, Rejection)
    assert result.reason.startswith("I can't move 200 mm forward: the straight line leaves the workspace")


def test_move_to_reaches_the_point_or_says_by_how_much_it_cannot(ctx):
    plan = assert_plan(say("move to x 150 y 50 z 60", ctx), ctx)
    tip = kinematics.forward(MODEL, plan.goal)
    np.testing.assert_allclose([tip.x, tip.y, tip.z], [150, 50, 60], atol=1e-6)
    far = say("move to x 400 y 0 z 50", ctx)
    assert isinstance(far, Rejection)
    assert far.reason.startswith("I can't reach that: target is") and "mm beyond reach" in far.reason


def test_poses_go_to_and_unknown_pose(ctx):
    plan = assert_plan(say("go to pose two", ctx), ctx)
    np.testing.assert_allclose(plan.goal, POSE_TWO)
    assert plan.description == "moving to pose 2"
    missing = say("go to pose three", ctx)
    assert isinstance(missing, Rejection) and "'3'" in missing.reason and "known: 2" in missing.reason


def test_gripper_and_holding(ctx):
    plan = assert_plan(say("close the gripper", ctx), ctx)
    assert plan.goal[5] == MODEL.gripper_closed_deg and plan.needs_confirmation is None
    grab = assert_plan(say("grab it", ctx), ctx)
    assert grab.holding_after is True
    ctx.holding = True
    ctx.current_joints = grab.goal
    for text in ("let go", "open the gripper", "open the gripper 10 degrees", "pick it up"):
        result = say(text, ctx)
        assert isinstance(result, Plan), text
        assert result.needs_confirmation and "holding" in result.needs_confirmation, text
    # Moves that keep the gripper closed do not ask.
    assert say("go home", ctx).needs_confirmation is None
    assert say("go to pose two", ctx).goal[5] == MODEL.gripper_closed_deg


def test_releasing_on_the_table_does_not_ask_and_dropping_from_high_up_does(ctx):
    grab = say("pick", ctx)
    assert isinstance(grab, Plan) and grab.holding_after is True and grab.needs_confirmation is None
    ctx.holding = True
    ctx.current_joints = grab.goal  # holding it, 50 mm above where it was picked
    place = assert_plan(say("place", ctx), ctx)
    assert place.needs_confirmation is None, "putting it down is what place is for"
    assert place.holding_after is False
    # The same opening asks, or not, by the fingertip's height when the gripper opens.
    high = kinematics.forward(MODEL, ctx.current_joints).z
    assert high > MODEL.z_min + planner.CONFIRM_RELEASE_ABOVE_MM
    drop = say("open the gripper", ctx)
    assert f"drop from {high - MODEL.z_min:.0f} mm above the table" in drop.needs_confirmation
    low = kinematics.inverse(MODEL, 180.0, 0.0, MODEL.z_min + planner.CONFIRM_RELEASE_ABOVE_MM - 5.0, -80.0)
    ctx.current_joints = np.array([*low[:5], ctx.current_joints[5]])
    assert say("open the gripper", ctx).needs_confirmation is None, "set down on the table by hand"


def test_a_sequence_that_plays_until_stopped_asks_first(ctx):
    from console.arm.poses import SequenceStep
    ctx.poses.save_sequence("5", [SequenceStep(pose="2"), SequenceStep(joints=tuple(HOME))])
    forever = say("loop sequence five forever", ctx)
    assert isinstance(forever, Plan) and forever.loop_steps
    assert "plays until you say stop" in forever.needs_confirmation
    assert say("play sequence five once", ctx).needs_confirmation is None


def test_large_fast_moves_ask_first_and_small_or_slow_ones_do_not(ctx):
    ctx.limits = ctx.limits.with_scale(1.0)
    big = say("go to pose two", ctx)  # shoulder turns 30, fine
    assert big.needs_confirmation is None
    ctx.current_joints = np.array([-80.0, 90.0, -90.0, 0.0, 0.0, 30.0])
    fast = say("turn left 160 degrees", ctx)
    assert "large move (160 degrees) at 100 % speed" in fast.needs_confirmation
    ctx.limits = ctx.limits.with_scale(0.5)
    assert say("turn left 160 degrees", ctx).needs_confirmation is None


def test_every_action_word_of_the_grammar_plans(ctx):
    for text in ("pick it up", "put it down", "grab it", "hold it", "let go", "dance", "wave", "go home",
                 "park", "nod yes"):
        assert_plan(say(text, ctx), ctx)
    for name in ("nod", "turn", "pick", "place", "grip", "hold", "release", "dance", "wave", "home", "park"):
        assert_plan(planner.plan(Intent("action", {"name": name}), ctx), ctx)


def test_pick_uses_a_saved_pick_pose_before_the_default_spot(ctx):
    default = assert_plan(say("pick it up", ctx), ctx)
    assert "the pick spot" in default.description
    grasp = np.concatenate((kinematics.inverse(MODEL, 160, -60, 30, -60), [30.0]))
    ctx.poses.save("pick", grasp)
    saved = assert_plan(say("pick it up", ctx), ctx)
    assert saved.description == "picking up at the pick pose"
    descend = next(s for s in saved.steps if s.label == "descend").trajectory
    tip = kinematics.forward(MODEL, descend.goal)
    np.testing.assert_allclose([tip.x, tip.y, tip.z], [160, -60, 30], atol=0.01)  # file keeps 0.001 deg


def test_extra_action_slots_turn_pick_place_and_sequences(ctx):
    turn = assert_plan(planner.plan(Intent("action", {"name": "turn", "direction": "right", "degrees": 20}), ctx),
                       ctx)
    assert turn.goal[0] == pytest.approx(-20.0)
    pp = planner.plan(Intent("action", {"name": "pick_place", "from_x": 170, "from_y": 0, "from_z": 20,
                                        "to_pose": "2"}), ctx)
    assert_plan(pp, ctx)
    assert pp.description.startswith("moving it from x 170 y 0 z 20 to pose 2")
    ctx.poses.save("a", HOME)
    from console.arm.poses import SequenceStep
    ctx.poses.save_sequence("demo", [SequenceStep(pose="a"), SequenceStep(pose="2", pause_s=0.2)])
    seq = planner.plan(Intent("play_sequence", {"sequence": "demo", "loops": 3}), ctx)
    assert_plan(seq, ctx)
    assert seq.description == "playing demo 3 times" and len(seq.steps) == 9
    forever = planner.plan(Intent("play_sequence", {"sequence": "demo", "loops": 0}), ctx)
    assert forever.loop_steps
    assert "don't know a sequence" in planner.plan(Intent("play_sequence", {"sequence": "nope"}), ctx).reason


def test_non_motion_intents_are_left_to_the_engine(ctx):
    for text in ("stop", "speed fifty percent", "status", "start listening"):
        result = say(text, ctx)
        assert isinstance(result, Rejection) and "not a motion command" in result.reason


def test_speed_ladder_and_percent():
    limits = motion.MotionLimits(speed_scale=0.5)
    faster, reply = planner.apply_speed(limits, intents.parse("faster"))
    assert faster.speed_scale == 0.75 and reply == "speed 75 percent"
    slower, _ = planner.apply_speed(limits, intents.parse("slow down"))
    assert slower.speed_scale == 0.25
    set_, reply = planner.apply_speed(limits, intents.parse("speed twenty percent"))
    assert set_.speed_scale == pytest.approx(0.2) and reply == "speed 20 percent"
    full = limits.with_scale(1.0)
    assert isinstance(planner.apply_speed(full, intents.parse("faster")), Rejection)
    assert isinstance(planner.apply_speed(limits.with_scale(0.1), intents.parse("slower")), Rejection)
    assert isinstance(planner.apply_speed(limits, Intent("speed", {"percent": 2})), Rejection)


def test_save_current_pose(ctx):
    ctx.current_joints = np.array(POSE_TWO)
    assert planner.save_current_pose(ctx, "tray") == "saved pose tray"
    np.testing.assert_allclose(ctx.poses.get("tray"), POSE_TWO)
    ctx.current_joints = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 30.0])
    with pytest.raises(PoseError, match="below its limit"):
        planner.save_current_pose(ctx, "bad")


safe_starts = st.tuples(*[st.floats(lo, hi) for lo, hi in zip(MODEL.min_deg, MODEL.max_deg)]).map(
    np.array).filter(lambda q: not safety.check_joints(MODEL, q))
jogs = st.builds(lambda j, d, n: Intent("jog", {"joint": j, "direction": d, "degrees": n}),
                 st.sampled_from(["base", "shoulder", "elbow", "wrist"]), st.sampled_from(["up", "down"]),
                 st.integers(1, 180))
moves = st.builds(lambda d, n: Intent("move", {"direction": d, "mm": n}),
                  st.sampled_from(list(planner.MOVE_DIRECTIONS)), st.integers(1, 300))


@settings(max_examples=80, deadline=None)
@given(start=safe_starts, intent=st.one_of(jogs, moves), scale=st.floats(0.05, 1.0))
def test_the_planner_never_returns_an_unsafe_plan(start, intent, scale):
    if intent.slots.get("joint") == "base":
        intent = Intent("jog", {**intent.slots, "direction": "left" if intent.slots["direction"] == "up"
                                else "right"})
    ctx = planner.PlanContext(MODEL, motion.MotionLimits(speed_scale=scale), start, None)
    result = planner.plan(intent, ctx)
    if isinstance(result, Rejection):
        assert result.reason
        return
    assert_plan(result, ctx)


def test_a_hand_written_pose_outside_the_limits_says_how_far_the_pose_itself_is_out(ctx):
    ctx.poses.path.write_text(ctx.poses.path.read_text().replace(
        "[poses]\n", "[poses]\ntray = [200.0, 90.0, -90.0, 0.0, 0.0, 30.0]\nlow = [0.0, 5.0, 0.0, -85.0, 0.0, 30.0]\n"))
    far = say("go to the tray", ctx)
    assert isinstance(far, Rejection)
    assert far.reason == ("pose 'tray' is outside the arm's limits: base 200.0 deg exceeds its limit 85.0 deg by "
                          "115.0 deg")
    assert "% of the way" not in far.reason
    pick = planner.plan(Intent("action", {"name": "pick", "pose": "low"}), ctx)
    assert isinstance(pick, Rejection) and pick.reason.startswith("pose 'low' is outside the arm's limits: fingertip")
    from console.arm.poses import SequenceStep
    ctx.poses.save_sequence("tour", [SequenceStep(pose="2"), SequenceStep(pose="tray")])
    tour = planner.plan(Intent("play_sequence", {"sequence": "tour"}), ctx)
    assert isinstance(tour, Rejection)
    assert tour.reason.startswith("step 2 of sequence 'tour' (tray) is outside the arm's limits: base 200.0 deg")


def test_a_move_to_an_unsafe_goal_names_the_goal_not_a_sample_on_the_way():
    goal = HOME.copy()
    goal[0] = 120.0
    traj = motion.Trajectory(np.array([0.0, 0.02, 0.04]), np.vstack([HOME, (HOME + goal) / 2, goal]))
    with pytest.raises(kinematics.Rejected) as err:
        motion.ensure_safe(MODEL, traj)
    assert err.value.message == "base 120.0 deg exceeds its limit 85.0 deg by 35.0 deg at the goal"


def test_everyday_phrasings_mean_what_people_mean(ctx):
    small = say("turn a little to the left", ctx)
    big = say("turn a lot to the right", ctx)
    assert small.goal[0] == pytest.approx(ctx.current_joints[0] + 5)
    assert big.goal[0] == pytest.approx(ctx.current_joints[0] - 30)
    assert say("close it", ctx).goal[5] == MODEL.gripper_closed_deg
    assert say("raise the wrist a bit", ctx).goal[3] == pytest.approx(ctx.current_joints[3] + 5)
    around = say("turn around", ctx)
    assert isinstance(around, Rejection) and "the base can only go" in around.reason
    np.testing.assert_allclose(say("come back", ctx).goal, say("go home", ctx).goal)


def test_a_bit_and_much_faster_walk_one_and_two_rungs_of_the_speed_ladder(ctx):
    def speed(text: str) -> float:
        limits, _ = planner.apply_speed(ctx.limits, intents.parse(text))
        return limits.speed_scale

    assert ctx.limits.speed_scale == 0.5
    assert speed("a bit faster") == speed("faster") == 0.75
    assert speed("much faster") == 1.0
    assert speed("a little slower") == 0.25 and speed("much slower") == 0.1


def test_put_it_down_here_places_under_the_fingertip(ctx):
    tip = kinematics.forward(MODEL, ctx.current_joints)
    plan = assert_plan(say("put it down here", ctx), ctx)
    opened = next(step for step in plan.steps if step.label == "open gripper")
    at = kinematics.forward(MODEL, opened.trajectory.joints[0])
    assert (at.x, at.y) == pytest.approx((tip.x, tip.y), abs=1.0)
    assert at.z == pytest.approx(planner.actions.DEFAULT_PLACE_XYZ[2], abs=1.0)
