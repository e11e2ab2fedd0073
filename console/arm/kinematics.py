"""Closed-form forward and inverse kinematics of the 5-DOF Lynx 6, scalar and vectorized.

Why closed form: it costs about a microsecond per target (a fraction of that vectorized), it is exact,
and it fails loudly. The published Lynx 6 equations are right only for a horizontal gripper and silently
go wrong elsewhere (quadrant loss behind the shoulder, division by zero on the base axis, NaN out of reach);
this module uses the atan2 form of DESIGN.md section 3 and turns every failure into a ``Rejected`` with a
reason that names what is wrong and by how much. Nothing is ever clamped or rescaled: a target the arm
cannot reach exactly is refused.

Conventions (docs/ARCHITECTURE.md): relative joint angles in degrees, counter-clockwise positive; base 0
along +x; shoulder 0 = humerus horizontal; elbow 0 = ulna in line with the humerus; wrist 0 = in line with
the ulna; pitch = gripper angle above horizontal. Origin on the table under the base axis, z up, mm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from console.arm.model import ARM_JOINTS, ArmModel

#: |cos(elbow)| above this is treated as the stretched (or fully folded) singularity.
SINGULARITY_LIMIT = 0.995
#: A target closer than this to the base axis keeps the previous base angle (atan2(0, 0) is meaningless).
AXIS_EPSILON_MM = 1e-6

# Integer rejection codes for the vectorized solver; 0 means solved.
OK, UNREACHABLE, SINGULARITY, BELOW_TABLE, JOINT_LIMIT = range(5)
CODE_NAMES = {
    OK: "ok",
    UNREACHABLE: "unreachable",
    SINGULARITY: "singularity",
    BELOW_TABLE: "below_table",
    JOINT_LIMIT: "joint_limit",
}


class Rejected(Exception):
    """A target the arm must not try to reach; ``code`` is machine-readable, ``message`` is for people."""

    def __init__(self, code: str, message: str, joint: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.joint = joint  # for joint_limit: which joint


@dataclass(frozen=True)
class Tip:
    """Fingertip position (mm) and gripper orientation (degrees)."""

    x: float
    y: float
    z: float
    pitch: float
    roll: float

    def as_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "z": self.z, "pitch": self.pitch, "roll": self.roll}


@dataclass(frozen=True)
class ArmPoints:
    """The arm as a polyline (each point x, y, z in mm): what the table check and the arm drawing need."""

    base: tuple[float, float, float]
    shoulder: tuple[float, float, float]
    elbow: tuple[float, float, float]
    wrist: tuple[float, float, float]
    tip: tuple[float, float, float]

    def as_list(self) -> list[tuple[float, float, float]]:
        return [self.base, self.shoulder, self.elbow, self.wrist, self.tip]


def _wrap_deg(angle: float) -> float:
    """Map an angle to (-180, 180]."""
    wrapped = math.fmod(angle + 180.0, 360.0)
    if wrapped <= 0.0:
        wrapped += 360.0
    return wrapped - 180.0


def _wrap_deg_array(angle: np.ndarray) -> np.ndarray:
    return 180.0 - np.mod(180.0 - angle, 360.0)


def points(model: ArmModel, joints: Sequence[float]) -> ArmPoints:
    """Forward kinematics of every arm point, from the first five joint angles (degrees)."""
    t1, q2, q3, q4 = (math.radians(a) for a in joints[:4])
    a2, a3, a4 = q2, q2 + q3, q2 + q3 + q4
    r_elbow = model.l1 * math.cos(a2)
    z_elbow = model.d1 + model.l1 * math.sin(a2)
    r_wrist = r_elbow + model.l2 * math.cos(a3)
    z_wrist = z_elbow + model.l2 * math.sin(a3)
    r_tip = r_wrist + model.l3 * math.cos(a4)
    z_tip = z_wrist + model.l3 * math.sin(a4)
    c, s = math.cos(t1), math.sin(t1)

    def at(r: float, z: float) -> tuple[float, float, float]:
        return (r * c, r * s, z)

    return ArmPoints(
        base=(0.0, 0.0, 0.0),
        shoulder=(0.0, 0.0, model.d1),
        elbow=at(r_elbow, z_elbow),
        wrist=at(r_wrist, z_wrist),
        tip=at(r_tip, z_tip),
    )


def forward(model: ArmModel, joints: Sequence[float]) -> Tip:
    """Fingertip pose from joint angles (5 or 6 values; the gripper angle is ignored)."""
    p = points(model, joints)
    pitch = _wrap_deg(joints[1] + joints[2] + joints[3])
    roll = float(joints[4]) if len(joints) > 4 else 0.0
    return Tip(p.tip[0], p.tip[1], p.tip[2], pitch, roll)


def forward_batch(model: ArmModel, joints: np.ndarray) -> np.ndarray:
    """Vectorized FK: (N, >=4) joint angles in degrees -> (N, 4) columns x, y, z, pitch."""
    q = np.radians(np.asarray(joints, dtype=float)[:, :4])
    t1, a2 = q[:, 0], q[:, 1]
    a3 = a2 + q[:, 2]
    a4 = a3 + q[:, 3]
    r = model.l1 * np.cos(a2) + model.l2 * np.cos(a3) + model.l3 * np.cos(a4)
    z = model.d1 + model.l1 * np.sin(a2) + model.l2 * np.sin(a3) + model.l3 * np.sin(a4)
    return np.column_stack((r * np.cos(t1), r * np.sin(t1), z, _wrap_deg_array(np.degrees(a4))))


def inverse(
    model: ArmModel,
    x: float,
    y: float,
    z: float,
    pitch: float = 0.0,
    roll: float = 0.0,
    previous_base: float | None = None,
) -> np.ndarray:
    """Joint angles (base, shoulder, elbow, wrist, wrist_rotate; degrees) that put the fingertip at x, y, z
    with the given gripper pitch and roll, elbow up.

    Pitch is measured in the arm's vertical plane, toward the way the base faces. A target behind the base
    (where the base cannot turn) is reached by leaning back over the shoulder with the base facing away from
    it, if the joints allow. ``previous_base`` is the base angle to keep when the target lies on the base
    axis, where any base angle is a solution. Raises ``Rejected`` when the target is below the table, out of
    reach, at the stretched-arm singularity, or needs a joint beyond its limits.
    """
    if z < model.z_min:
        raise Rejected("below_table", f"fingertip would be {model.z_min - z:.1f} mm below the table limit "
                                      f"(z {z:.1f} mm < z_min {model.z_min:.1f} mm)")
    r = math.hypot(x, y)
    if r < AXIS_EPSILON_MM:
        t1 = math.radians(previous_base if previous_base is not None else 0.0)
        return _solve_in_plane(model, t1, 0.0, z, pitch, roll)
    t1 = math.atan2(y, x)
    try:
        return _solve_in_plane(model, t1, r, z, pitch, roll)
    except Rejected as facing:
        try:
            return _solve_in_plane(model, t1 + math.pi, -r, z, pitch, roll)
        except Rejected:
            raise facing from None  # the reason for the natural (facing) pose is the one people expect


def _solve_in_plane(model: ArmModel, t1: float, r: float, z: float, pitch: float, roll: float) -> np.ndarray:
    """Solve with the base at ``t1`` (radians) and the target at signed distance ``r`` in the arm's plane."""
    psi = math.radians(pitch)
    rw = r - model.l3 * math.cos(psi)
    hw = z - model.d1 - model.l3 * math.sin(psi)
    l1, l2 = model.l1, model.l2
    c = (rw * rw + hw * hw - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if abs(c) > 1.0:
        raise Rejected("unreachable", _unreachable_message(model, math.hypot(rw, hw)))
    if abs(c) > SINGULARITY_LIMIT:
        raise Rejected("singularity", _singularity_message(model, c))
    s = math.sqrt(1.0 - c * c)
    q3 = -math.atan2(s, c)
    q2 = math.atan2(hw, rw) + math.atan2(l2 * s, l1 + l2 * c)
    q2_deg = _wrap_deg(math.degrees(q2))
    q3_deg = math.degrees(q3)
    q4_deg = _wrap_deg(pitch - q2_deg - q3_deg)
    angles = (_wrap_deg(math.degrees(t1)), q2_deg, q3_deg, q4_deg, float(roll))
    # The fingertip was checked by the caller and the wrist height is hw + d1; the elbow is the third point.
    z_elbow = model.d1 + l1 * math.sin(math.radians(q2_deg))
    for name, height in (("elbow", z_elbow), ("wrist", hw + model.d1)):
        if height < model.z_min - 1e-9:
            raise Rejected("below_table", f"{name} would be {model.z_min - height:.1f} mm below the table "
                                          f"limit (z_min {model.z_min:.1f} mm)")
    _check_limits(model, angles)
    return np.array(angles)


def _unreachable_message(model: ArmModel, wrist_distance: float) -> str:
    longest = model.l1 + model.l2
    if wrist_distance > longest:
        return f"target is {wrist_distance - longest:.1f} mm beyond reach"
    shortest = abs(model.l1 - model.l2)
    return f"target is {shortest - wrist_distance:.1f} mm too close to the shoulder"


def _singularity_message(model: ArmModel, c: float) -> str:
    l1, l2 = model.l1, model.l2
    limit = SINGULARITY_LIMIT if c > 0 else -SINGULARITY_LIMIT
    edge = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * limit)
    now = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c)
    if c > 0:
        return (f"target needs the arm almost straight (singularity): move it {now - edge:.1f} mm closer")
    return f"target needs the arm fully folded (singularity): move it {edge - now:.1f} mm further out"


def _check_limits(model: ArmModel, q: Sequence[float]) -> None:
    for spec, angle in zip(model.joints, q):
        name = spec.name
        if angle > spec.max_deg + 1e-9:
            raise Rejected("joint_limit", f"{name} {angle:.1f} deg exceeds its limit {spec.max_deg:.1f} deg "
                                          f"by {angle - spec.max_deg:.1f} deg", joint=name)
        if angle < spec.min_deg - 1e-9:
            raise Rejected("joint_limit", f"{name} {angle:.1f} deg is below its limit {spec.min_deg:.1f} deg "
                                          f"by {spec.min_deg - angle:.1f} deg", joint=name)


def inverse_batch(
    model: ArmModel,
    xyz: np.ndarray,
    pitch: np.ndarray | float = 0.0,
    roll: np.ndarray | float = 0.0,
    previous_base: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized IK for N targets: returns (q (N, 5) degrees, ok (N,) bool, code (N,) int).

    Same rules and the same choice between facing the target and leaning back as the scalar ``inverse``,
    so both solvers give the same angles and reject a target for the same reason. Rejected rows carry NaN.
    """
    xyz = np.asarray(xyz, dtype=float)
    n = xyz.shape[0]
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pitch_deg = np.broadcast_to(np.asarray(pitch, dtype=float), (n,))
    roll_deg = np.broadcast_to(np.asarray(roll, dtype=float), (n,))
    r = np.hypot(x, y)
    on_axis = r < AXIS_EPSILON_MM
    t1 = np.where(on_axis, math.radians(previous_base), np.arctan2(y, x))
    r = np.where(on_axis, 0.0, r)
    q, code = _solve_in_plane_batch(model, t1, r, z, pitch_deg, roll_deg)
    q_back, code_back = _solve_in_plane_batch(model, t1 + np.pi, -r, z, pitch_deg, roll_deg)
    use_back = (code != OK) & (code_back == OK) & ~on_axis
    q[use_back] = q_back[use_back]
    code[use_back] = OK
    code[z < model.z_min] = BELOW_TABLE  # checked first of all, as in ``inverse``
    ok = code == OK
    q[~ok] = np.nan
    return q, ok, code


def _solve_in_plane_batch(model: ArmModel, t1: np.ndarray, r: np.ndarray, z: np.ndarray, pitch_deg: np.ndarray,
                          roll_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    psi = np.radians(pitch_deg)
    rw = r - model.l3 * np.cos(psi)
    hw = z - model.d1 - model.l3 * np.sin(psi)
    l1, l2 = model.l1, model.l2
    c = (rw * rw + hw * hw - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    s = np.sqrt(np.clip(1.0 - c * c, 0.0, None))
    q3 = -np.arctan2(s, c)
    q2 = np.arctan2(hw, rw) + np.arctan2(l2 * s, l1 + l2 * c)
    q2_deg = _wrap_deg_array(np.degrees(q2))
    q3_deg = np.degrees(q3)
    q4_deg = _wrap_deg_array(pitch_deg - q2_deg - q3_deg)
    q = np.column_stack((_wrap_deg_array(np.degrees(t1)), q2_deg, q3_deg, q4_deg, roll_deg))

    z_elbow = model.d1 + l1 * np.sin(np.radians(q2_deg))
    z_wrist = hw + model.d1
    lo = np.array([model.joint(j).min_deg for j in ARM_JOINTS]) - 1e-9
    hi = np.array([model.joint(j).max_deg for j in ARM_JOINTS]) + 1e-9
    low_points = (z_elbow < model.z_min - 1e-9) | (z_wrist < model.z_min - 1e-9) | (z < model.z_min - 1e-9)

    # Assign from the last check to the first so the earliest failing check wins, as in ``inverse``.
    code = np.zeros(len(r), dtype=np.int8)
    code[np.any((q < lo) | (q > hi), axis=1)] = JOINT_LIMIT
    code[low_points] = BELOW_TABLE
    code[np.abs(c) > SINGULARITY_LIMIT] = SINGULARITY
    code[np.abs(c) > 1.0] = UNREACHABLE
    return q, code
