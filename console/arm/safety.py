"""The one place that decides whether a joint vector is safe to command.

IK, the motion planner (every intermediate setpoint), the pose editor and the engine all ask the same
question, so they all call ``check_joints``: joint limits, and every arm point above the table.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from console.arm import kinematics
from console.arm.model import JOINTS, ArmModel

TOLERANCE_DEG = 1e-6


def limit_violations(model: ArmModel, joints: Sequence[float]) -> list[str]:
    problems = []
    for spec, angle in zip(model.joints, joints):
        if not np.isfinite(angle):
            problems.append(f"{spec.name} angle is not a number")
        elif angle > spec.max_deg + TOLERANCE_DEG:
            problems.append(f"{spec.name} {angle:.1f} deg exceeds its limit {spec.max_deg:.1f} deg "
                            f"by {angle - spec.max_deg:.1f} deg")
        elif angle < spec.min_deg - TOLERANCE_DEG:
            problems.append(f"{spec.name} {angle:.1f} deg is below its limit {spec.min_deg:.1f} deg "
                            f"by {spec.min_deg - angle:.1f} deg")
    return problems


def table_violations(model: ArmModel, joints: Sequence[float]) -> list[str]:
    p = kinematics.points(model, joints)
    problems = []
    for name, point in (("elbow", p.elbow), ("wrist", p.wrist), ("fingertip", p.tip)):
        if point[2] < model.z_min - 1e-9:
            problems.append(f"{name} would be {model.z_min - point[2]:.1f} mm below the table limit "
                            f"(z_min {model.z_min:.1f} mm)")
    return problems


def check_joints(model: ArmModel, joints: Sequence[float]) -> list[str]:
    """Human-readable reasons the joint vector (6 angles, JOINTS order) is unsafe; empty when it is safe."""
    if len(joints) != len(JOINTS):
        return [f"expected {len(JOINTS)} joint angles, got {len(joints)}"]
    problems = limit_violations(model, joints)
    if problems:
        return problems
    return table_violations(model, joints)


def check_joints_batch(model: ArmModel, joints: np.ndarray) -> np.ndarray:
    """Vectorized ``check_joints`` for (N, 6) joint vectors: a boolean mask of the safe rows."""
    q = np.asarray(joints, dtype=float)
    lo = np.array(model.min_deg) - TOLERANCE_DEG
    hi = np.array(model.max_deg) + TOLERANCE_DEG
    within = np.all((q >= lo) & (q <= hi), axis=1)
    r = np.radians(q[:, 1:4])
    a2, a3, a4 = r[:, 0], r[:, 0] + r[:, 1], r[:, 0] + r[:, 1] + r[:, 2]
    z_elbow = model.d1 + model.l1 * np.sin(a2)
    z_wrist = z_elbow + model.l2 * np.sin(a3)
    z_tip = z_wrist + model.l3 * np.sin(a4)
    above = np.minimum(np.minimum(z_elbow, z_wrist), z_tip) >= model.z_min - 1e-9
    return within & above
