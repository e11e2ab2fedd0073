"""Forward/inverse kinematics: round trips over the workspace, the paper's failure cases, every rejection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from console.arm import kinematics as k
from console.arm import safety
from console.arm.model import ArmModel

MODEL = ArmModel.lynx6()


def joint_vectors():
    """Joint vectors inside every joint's limits (5 arm joints + gripper)."""
    return st.tuples(*(st.floats(j.min_deg, j.max_deg, allow_nan=False) for j in MODEL.joints))


def elbow_cosine(q) -> float:
    return math.cos(math.radians(q[2]))


def solvable(q) -> bool:
    """Configurations the IK must recover: safe, and away from the straight/folded singularity."""
    return not safety.check_joints(MODEL, q) and abs(elbow_cosine(q)) <= k.SINGULARITY_LIMIT - 1e-6


@settings(max_examples=400, deadline=None)
@given(joint_vectors())
def test_ik_of_fk_recovers_the_joints(q):
    assume(solvable(q))
    tip = k.forward(MODEL, q)
    solved = k.inverse(MODEL, tip.x, tip.y, tip.z, tip.pitch, tip.roll, previous_base=q[0])
    np.testing.assert_allclose(solved, q[:5], atol=1e-6)


@settings(max_examples=400, deadline=None)
@given(joint_vectors())
def test_fk_of_ik_reaches_the_target_within_a_micrometre(q):
    assume(solvable(q))
    target = k.forward(MODEL, q)
    solved = k.inverse(MODEL, target.x, target.y, target.z, target.pitch, target.roll)
    reached = k.forward(MODEL, solved)
    assert math.dist((reached.x, reached.y, reached.z), (target.x, target.y, target.z)) < 1e-6
    assert abs(k._wrap_deg(reached.pitch - target.pitch)) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.floats(-400, 400), st.floats(-400, 400), st.floats(-100, 450), st.floats(-180, 180))
def test_ik_either_solves_exactly_or_rejects_with_a_reason(x, y, z, pitch):
    try:
        q = k.inverse(MODEL, x, y, z, pitch)
    except k.Rejected as err:
        assert err.code in k.CODE_NAMES.values() and err.message
        return
    tip = k.forward(MODEL, q)
    assert math.dist((tip.x, tip.y, tip.z), (x, y, z)) < 1e-6
    assert not safety.check_joints(MODEL, [*q, 30.0])


def test_vectorized_solver_agrees_with_the_scalar_one():
    rng = np.random.default_rng(7)
    n = 3000
    xyz = np.column_stack((rng.uniform(-100, 380, n), rng.uniform(-380, 380, n), rng.uniform(-20, 420, n)))
    pitch = rng.uniform(-120, 60, n)
    q, ok, code = k.inverse_batch(MODEL, xyz, pitch)
    assert ok.any() and (~ok).any()
    for i in range(n):
        try:
            expected = k.inverse(MODEL, *xyz[i], pitch[i])
        except k.Rejected as err:
            assert not ok[i] and k.CODE_NAMES[int(code[i])] == err.code, (xyz[i], pitch[i])
            assert np.isnan(q[i]).all()
        else:
            assert ok[i], (xyz[i], pitch[i], k.CODE_NAMES[int(code[i])])
            np.testing.assert_allclose(q[i], expected, atol=1e-9)


def test_vectorized_fk_matches_scalar_fk():
    rng = np.random.default_rng(3)
    lo, hi = np.array(MODEL.min_deg), np.array(MODEL.max_deg)
    q = rng.uniform(lo, hi, size=(200, 6))
    batch = k.forward_batch(MODEL, q)
    for row, expected in zip(q, batch):
        tip = k.forward(MODEL, row)
        np.testing.assert_allclose((tip.x, tip.y, tip.z, tip.pitch), expected, atol=1e-9)


# --- the published equations' failure cases ---------------------------------------------------------------


def test_target_behind_the_shoulder_keeps_its_quadrant():
    # Horizontal gripper with the fingertip 60 mm out: the wrist point is 48 mm BEHIND the shoulder axis,
    # where arctan(b/a) would flip the humerus into the wrong quadrant.
    q = k.inverse(MODEL, 60.0, 0.0, 200.0, pitch=0.0)
    wrist = k.points(MODEL, q).wrist
    assert wrist[0] < 0  # really behind
    assert q[1] > 90  # humerus leans back
    tip = k.forward(MODEL, q)
    assert (tip.x, tip.z) == pytest.approx((60.0, 200.0), abs=1e-9)


def test_target_on_the_base_axis_keeps_the_previous_base_angle():
    q = k.inverse(MODEL, 0.0, 0.0, 300.0, pitch=90.0, previous_base=30.0)
    assert q[0] == pytest.approx(30.0)
    tip = k.forward(MODEL, q)
    assert (tip.x, tip.y, tip.z, tip.pitch) == pytest.approx((0.0, 0.0, 300.0, 90.0), abs=1e-9)
    assert k.inverse(MODEL, 0.0, 0.0, 300.0, pitch=90.0)[0] == 0.0


def test_straight_arm_is_a_singularity_not_a_wrong_answer():
    stretched = MODEL.d1 + MODEL.l1 + MODEL.l2 + MODEL.l3 - 0.1  # straight up, gripper vertical
    with pytest.raises(k.Rejected) as err:
        k.inverse(MODEL, 0.0, 0.0, stretched, pitch=90.0)
    assert err.value.code == "singularity"
    assert "mm closer" in err.value.message


def test_out_of_reach_says_by_how_much():
    with pytest.raises(k.Rejected) as err:
        k.inverse(MODEL, 500.0, 0.0, 100.0)
    assert err.value.code == "unreachable"
    beyond = math.hypot(500.0 - MODEL.l3, 100.0 - MODEL.d1) - (MODEL.l1 + MODEL.l2)
    assert f"{beyond:.1f} mm beyond reach" in err.value.message


def test_too_close_to_the_shoulder_is_unreachable():
    # Wrist point nearly on the shoulder axis: closer than |l1 - l2| can fold.
    with pytest.raises(k.Rejected) as err:
        k.inverse(MODEL, MODEL.l3, 0.0, MODEL.d1 + 2.0, pitch=0.0)
    assert err.value.code == "unreachable" and "too close" in err.value.message


@pytest.mark.parametrize(
    ("target", "pitch", "part"),
    [
        ((200.0, 0.0, 5.0), -90.0, "fingertip"),  # the fingertip itself under z_min
        ((180.0, 0.0, 15.0), 60.0, "wrist"),  # gripper pointing up from low down: the wrist dips under
    ],
)
def test_below_the_table_names_the_point(target, pitch, part):
    with pytest.raises(k.Rejected) as err:
        k.inverse(MODEL, *target, pitch=pitch)
    assert err.value.code == "below_table"
    assert err.value.message.startswith(part)


def test_elbow_below_the_table_is_rejected_too():
    low = ArmModel(z_min=150.0)  # a raised "table": the elbow of a far, low reach dips under it
    with pytest.raises(k.Rejected) as err:
        k.inverse(low, 330.0, 0.0, 160.0, pitch=0.0)
    assert err.value.code == "below_table" and err.value.message.startswith("elbow")


def test_joint_limit_names_the_joint_and_the_excess():
    with pytest.raises(k.Rejected) as err:
        k.inverse(MODEL, -250.0, 10.0, 100.0)  # behind the base, too far to lean back to
    assert err.value.code == "joint_limit"
    assert err.value.message.startswith("base") and "exceeds its limit 85.0 deg" in err.value.message


def test_every_rejection_code_is_reachable_in_the_batch_solver():
    targets = np.array([[200, 0, 100], [500, 0, 100], [0, 0, 425.3], [200, 0, 0], [-250, 10, 100]], float)
    pitch = np.array([0, 0, 90, 0, 0], float)
    _, ok, code = k.inverse_batch(MODEL, targets, pitch)
    assert ok[0]
    assert [k.CODE_NAMES[int(c)] for c in code[1:]] == ["unreachable", "singularity", "below_table",
                                                         "joint_limit"]


def test_points_start_at_the_base_and_end_at_the_tip():
    p = k.points(MODEL, MODEL.home)
    assert p.base == (0.0, 0.0, 0.0) and p.shoulder == (0.0, 0.0, MODEL.d1)
    assert p.elbow == pytest.approx((0.0, 0.0, MODEL.d1 + MODEL.l1))
    assert p.tip == pytest.approx((MODEL.l2 + MODEL.l3, 0.0, MODEL.d1 + MODEL.l1))


def test_target_behind_the_base_is_reached_by_leaning_back():
    # The base cannot turn to face x < 0, but a target just behind the axis is reachable with the base at 0
    # and the shoulder past vertical.
    q = k.inverse(MODEL, -20.0, 0.0, 320.0, pitch=90.0)
    assert q[0] == pytest.approx(0.0) and q[1] > 90
    tip = k.forward(MODEL, q)
    assert (tip.x, tip.y, tip.z) == pytest.approx((-20.0, 0.0, 320.0), abs=1e-9)
