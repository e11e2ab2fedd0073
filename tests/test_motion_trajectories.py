"""Motion primitives: min-jerk joint moves and Cartesian lines obey limits, reach and the table.

The property tests draw random poses, limits and speed scales and check every generated sample against the
limits with the finite differences the wire will see (tolerance: float rounding only, see console/arm/motion.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from console.arm import kinematics, motion, safety
from console.arm.kinematics import Rejected
from console.arm.model import ArmModel

MODEL = ArmModel.lynx6()
LO = np.array(MODEL.min_deg)
HI = np.array(MODEL.max_deg)
HOME = np.array(MODEL.home)


def joint_vectors() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*[st.floats(lo, hi) for lo, hi in zip(LO, HI)]).map(np.array)


def limit_sets() -> st.SearchStrategy[motion.MotionLimits]:
    speeds = st.lists(st.floats(5.0, 280.0), min_size=6, max_size=6)
    accels = st.lists(st.floats(20.0, 2000.0), min_size=6, max_size=6)
    scales = st.floats(0.05, 1.0)
    return st.builds(motion.MotionLimits, speeds, accels, scales)


def safe_vectors() -> st.SearchStrategy[np.ndarray]:
    return joint_vectors().filter(lambda q: not safety.check_joints(MODEL, q))


@settings(max_examples=200, deadline=None)
@given(start=safe_vectors(), goal=safe_vectors(), limits=limit_sets())
def test_joint_move_never_breaks_a_limit(start, goal, limits):
    try:
        traj = motion.joint_move(MODEL, limits, start, goal)
    except Rejected as err:
        # Only a sweep through the table may refuse a move between two safe poses.
        assert err.code == "below_table"
        return
    np.testing.assert_array_equal(traj.joints[0], start)
    np.testing.assert_array_equal(traj.joints[-1], goal)
    assert np.allclose(np.diff(traj.times), 0.02)
    assert motion.check_trajectory(MODEL, limits, traj) == []
    assert np.all(traj.joints >= LO - 1e-9) and np.all(traj.joints <= HI + 1e-9)


@settings(max_examples=100, deadline=None)
@given(start=safe_vectors(), goal=safe_vectors(), limits=limit_sets())
def test_joint_move_is_not_needlessly_slow_and_moves_monotonically(start, goal, limits):
    try:
        traj = motion.joint_move(MODEL, limits, start, goal)
    except Rejected:
        return
    assume(len(traj) > 20)
    # The slowest joint runs close to one of its limits (rounding to whole frames costs at most one frame).
    assert motion.limit_ratio(traj, limits) > 0.8
    # Monotone progress: each joint moves one way only, so the arm never backtracks.
    steps = np.diff(traj.joints, axis=0) * np.sign(goal - start)
    assert np.all(steps >= -1e-9)


def test_all_joints_arrive_together_and_start_and_end_at_rest():
    goal = np.array([40.0, 100.0, -100.0, -20.0, 30.0, 50.0])
    traj = motion.joint_move(MODEL, motion.MotionLimits(), HOME, goal)
    # Every joint covers the same fraction of its way at every sample: a straight line in joint space.
    fraction = (traj.joints - HOME) / (goal - HOME)
    assert np.allclose(fraction, fraction[:, :1])
    vel, acc = motion.finite_differences(traj)
    assert np.all(np.abs(vel[0]) < 0.05 * np.max(np.abs(vel), axis=0))
    assert np.all(np.abs(vel[-1]) < 0.05 * np.max(np.abs(vel), axis=0))


def test_speed_scale_stretches_time():
    goal = np.array([60.0, 120.0, -60.0, 30.0, 0.0, 10.0])
    full = motion.joint_move(MODEL, motion.MotionLimits(speed_scale=1.0), HOME, goal)
    half = motion.joint_move(MODEL, motion.MotionLimits(speed_scale=0.5), HOME, goal)
    assert half.duration == pytest.approx(2 * full.duration, abs=0.02 * 2)
    assert full.duration > 0.5


def test_zero_move_is_one_sample_at_the_goal():
    traj = motion.joint_move(MODEL, motion.MotionLimits(), HOME, HOME)
    assert len(traj) == 1
    np.testing.assert_array_equal(traj.goal, HOME)


def test_a_sweep_through_the_table_is_rejected_although_both_ends_are_safe():
    start = np.array([0.0, 141.0, -119.0, 23.0, 0.0, 30.0])
    goal = np.array([0.0, 17.0, -157.0, -73.0, 0.0, 30.0])
    assert safety.check_joints(MODEL, start) == [] and safety.check_joints(MODEL, goal) == []
    with pytest.raises(Rejected) as info:
        motion.joint_move(MODEL, motion.MotionLimits(), start, goal)
    assert info.value.code == "below_table"
    assert "below the table" in info.value.message and "% of the way" in info.value.message


def test_goal_beyond_a_joint_limit_is_rejected():
    goal = HOME.copy()
    goal[0] = 120.0
    with pytest.raises(Rejected) as info:
        motion.joint_move(MODEL, motion.MotionLimits(), HOME, goal)
    assert info.value.code == "joint_limit"
    assert "base" in info.value.message


def _distance_from_line(points: np.ndarray) -> float:
    p0, p1 = points[0], points[-1]
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    rel = points - p0
    return float(np.max(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)))


def test_cartesian_line_is_straight_and_lands_on_the_goal():
    tip = kinematics.forward(MODEL, HOME)
    goal = (tip.x - 60.0, tip.y + 80.0, tip.z - 100.0)
    limits = motion.MotionLimits()
    traj = motion.cartesian_line(MODEL, limits, HOME, goal)
    xyz = kinematics.forward_batch(MODEL, traj.joints)[:, :3]
    assert _distance_from_line(xyz) < 0.01
    np.testing.assert_allclose(xyz[-1], goal, atol=1e-6)
    # Pitch is kept, the gripper is untouched.
    assert np.allclose(kinematics.forward_batch(MODEL, traj.joints)[:, 3], tip.pitch, atol=1e-6)
    assert np.all(traj.joints[:, 5] == HOME[5])
    assert motion.check_trajectory(MODEL, limits, traj) == []


def test_cartesian_line_out_of_reach_is_rejected_with_the_distance():
    with pytest.raises(Rejected) as info:
        motion.cartesian_line(MODEL, motion.MotionLimits(), HOME, (400.0, 0.0, 100.0))
    assert info.value.code == "unreachable"
    assert "mm along" in info.value.message and "beyond reach" in info.value.message


def test_cartesian_line_into_the_table_is_rejected():
    tip = kinematics.forward(MODEL, HOME)
    with pytest.raises(Rejected) as info:
        motion.cartesian_line(MODEL, motion.MotionLimits(), HOME, (tip.x, tip.y, -5.0, -90.0))
    assert info.value.code == "below_table"


def reachable_starts() -> st.SearchStrategy[np.ndarray]:
    # Safe poses whose fingertip the IK can solve again (not at the stretched or folded singularity).
    def solvable(q: np.ndarray) -> bool:
        if safety.check_joints(MODEL, q):
            return False
        t = kinematics.forward(MODEL, q)
        try:
            kinematics.inverse(MODEL, t.x, t.y, t.z, t.pitch, q[4])
        except Rejected:
            return False
        return True

    return joint_vectors().filter(solvable)


@settings(max_examples=100, deadline=None)
@given(
    start=reachable_starts(),
    offset=st.tuples(st.floats(-80, 80), st.floats(-80, 80), st.floats(-80, 80)),
    scale=st.floats(0.05, 1.0),
)
def test_cartesian_line_never_breaks_a_limit(start, offset, scale):
    limits = motion.MotionLimits(speed_scale=scale)
    tip = kinematics.forward(MODEL, start)
    goal = np.array([tip.x, tip.y, tip.z]) + np.array(offset)
    assume(np.linalg.norm(offset) > 1.0)
    try:
        traj = motion.cartesian_line(MODEL, limits, start, goal)
    except Rejected as err:
        assert err.code in {"unreachable", "singularity", "below_table", "joint_limit"}
        return
    assert motion.check_trajectory(MODEL, limits, traj) == []
    xyz = kinematics.forward_batch(MODEL, traj.joints)[:, :3]
    assert _distance_from_line(xyz) < 0.05
    np.testing.assert_allclose(xyz[-1], goal, atol=1e-6)
    np.testing.assert_array_equal(traj.joints[0], start)


def test_hold_stays_put_for_the_given_time():
    traj = motion.hold(HOME, 0.5)
    assert traj.duration == pytest.approx(0.5)
    assert np.all(traj.joints == HOME)


def test_limits_validate_their_values():
    with pytest.raises(ValueError):
        motion.MotionLimits(speed_scale=0.0)
    with pytest.raises(ValueError):
        motion.MotionLimits(max_speed_deg_s=np.ones(5))
    with pytest.raises(ValueError):
        motion.MotionLimits(max_accel_deg_s2=-np.ones(6))


def test_default_speeds_stay_below_the_hs422_no_load_speed():
    no_load = 60.0 / 0.21  # ~286 deg/s
    assert np.all(motion.MotionLimits().max_speed_deg_s < no_load)


def test_limits_from_a_config_section():
    class Section:
        max_speed_deg_s = {"base": 45.0}
        max_accel_deg_s2 = None
        speed_percent = 50

    limits = motion.MotionLimits.from_config(Section())
    assert limits.max_speed_deg_s[0] == 45.0
    assert limits.max_speed_deg_s[1] == motion.DEFAULT_MAX_SPEED_DEG_S[1]
    assert limits.speed_scale == 0.5
    assert math.isclose(limits.accel[0], motion.DEFAULT_MAX_ACCEL_DEG_S2[0] * 0.25)


@settings(max_examples=100, deadline=None)
@given(start=safe_vectors(), goal=safe_vectors(), limits=limit_sets())
def test_wire_pulses_of_a_move_stay_within_speed_and_limits(start, goal, limits):
    """The same property in what goes on the wire: whole microseconds, clamped to each channel's window."""
    from console.arm import servo

    try:
        traj = motion.joint_move(MODEL, limits, start, goal)
    except Rejected:
        return
    pulses = np.array([servo.joints_to_pulses(MODEL, q) for q in traj.joints], dtype=float)
    order = [j.channel for j in MODEL.joints]
    by_joint = pulses[:, order]
    us_per_deg = np.array([j.servo.us_per_deg for j in MODEL.joints])
    lo = np.array([servo.angle_to_pulse(j.servo, j.min_deg) for j in MODEL.joints])
    hi = np.array([servo.angle_to_pulse(j.servo, j.max_deg) for j in MODEL.joints])
    assert np.all(by_joint >= np.minimum(lo, hi)) and np.all(by_joint <= np.maximum(lo, hi))
    if len(traj) > 1:
        # Rounding to whole microseconds: at most 1 us per frame beyond the exact sample difference.
        assert np.all(np.abs(np.diff(by_joint, axis=0)) <= limits.speed * us_per_deg * traj.dt + 1.0)


# ---------------------------------------------------------------------------------------------- unsafe starts

LOW = np.array(MODEL.max_deg)  # every joint at its limit: the fingertip is below the table limit


def _through(*poses: np.ndarray) -> motion.Trajectory:
    joints = np.vstack(poses)
    return motion.Trajectory(np.arange(len(joints)) * motion.FRAME_S, joints)


def test_a_motion_may_leave_an_unsafe_start():
    assert any("fingertip" in p for p in safety.check_joints(MODEL, LOW))
    traj = motion.joint_move(MODEL, motion.MotionLimits(), LOW, HOME)  # would raise if the start were refused
    assert np.allclose(traj.joints[0], LOW) and np.allclose(traj.joints[-1], HOME)
    assert safety.first_unsafe(MODEL, traj.joints) is None
    beyond = HOME.copy()
    beyond[0] = MODEL.max_deg[0] + 3.0  # a board found 3 deg past the base limit
    assert safety.first_unsafe(MODEL, motion.joint_move(MODEL, motion.MotionLimits(), beyond, HOME).joints) is None


def test_a_motion_from_an_unsafe_start_must_not_go_deeper_nor_come_back():
    start = LOW.copy()
    start[3] -= 0.5  # the fingertip 1.2 mm below the limit; the wrist at its limit tips it 1.4 mm below
    deeper = LOW
    assert 0 < safety.unsafety(MODEL, start)[0, 8] < safety.unsafety(MODEL, deeper)[0, 8]
    assert safety.first_unsafe(MODEL, _through(start, deeper, HOME).joints) == 1
    with pytest.raises(Rejected, match="fingertip .* below the table .* at 50 % of the way"):
        motion.ensure_safe(MODEL, _through(start, deeper, HOME))
    # out, then back in: refused where it comes back
    assert safety.first_unsafe(MODEL, _through(LOW, HOME, LOW, HOME).joints) == 2
    past = HOME.copy()
    past[0] = MODEL.max_deg[0] + 3.0
    further = past.copy()
    further[0] += 1.0
    assert safety.first_unsafe(MODEL, _through(past, further, HOME).joints) == 1
    # an unsafe goal is still named as the goal
    with pytest.raises(Rejected, match="at the goal"):
        motion.ensure_safe(MODEL, _through(LOW, LOW))
    assert safety.first_unsafe(MODEL, np.array([[np.nan] * 6, HOME])) == 0


def test_the_executor_lets_the_same_plan_go_as_the_planner():
    from console.arm.actions import home

    plan = home(MODEL, motion.MotionLimits(), LOW)
    assert [safety.first_unsafe(MODEL, step.trajectory.joints) for step in plan.all_steps()] == [None]
