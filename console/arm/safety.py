"""The one place that decides whether a joint vector is safe to command.

IK, the motion planner (every intermediate setpoint), the pose editor and the engine all ask the same
question, so they all call ``check_joints``: joint limits, and every arm point above the table. Whole
trajectories go through ``first_unsafe`` (the planner's check and the executor's last gate alike), which
also lets a motion leave an unsafe start.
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
    return ~np.any(unsafety(model, joints) > 0.0, axis=1)


def unsafety(model: ArmModel, joints: np.ndarray) -> np.ndarray:
    """How far each of (N, 6) joint vectors is outside the safe set, per cause: (N, 9), all zero when safe.

    Columns: the six joints' excess over their limits (degrees), then the elbow's, the wrist's and the
    fingertip's depth below the table limit (mm). A vector with a non-finite angle is infinitely unsafe.
    """
    q = np.atleast_2d(np.asarray(joints, dtype=float))
    finite = np.all(np.isfinite(q), axis=1)
    q = np.where(np.isfinite(q), q, 0.0)
    lo = np.array(model.min_deg) - TOLERANCE_DEG
    hi = np.array(model.max_deg) + TOLERANCE_DEG
    excess = np.maximum(0.0, np.maximum(q - hi, lo - q))
    r = np.radians(q[:, 1:4])
    a2, a3, a4 = r[:, 0], r[:, 0] + r[:, 1], r[:, 0] + r[:, 1] + r[:, 2]
    z_elbow = model.d1 + model.l1 * np.sin(a2)
    z_wrist = z_elbow + model.l2 * np.sin(a3)
    z_tip = z_wrist + model.l3 * np.sin(a4)
    depth = np.maximum(0.0, (model.z_min - 1e-9) - np.column_stack((z_elbow, z_wrist, z_tip)))
    sizes = np.hstack((excess, depth))
    sizes[~finite] = np.inf
    return sizes


def first_unsafe(model: ArmModel, joints: np.ndarray) -> int | None:
    """The first sample of a trajectory (N, 6) that must not be sent, or None when all of it may be.

    Every sample must be safe, with one exception: a trajectory may start outside the safe set and leave
    it. Raw-pulse moves (calibration, end stops) and a board found off its limits at start-up leave the arm
    there, and refusing every motion from such a pose would leave no way back. So samples before the first
    safe one are allowed while no violation grows (each joint's excess and each point's depth only
    shrink), and from the first safe sample on every sample must be safe.
    """
    sizes = unsafety(model, joints)
    bad = np.any(sizes > 0.0, axis=1)
    if not bad[0] or not np.all(np.isfinite(sizes[0])):
        return int(np.argmax(bad)) if np.any(bad) else None
    growing = np.any(np.diff(sizes, axis=0) > 1e-9, axis=1)
    if not np.all(bad):
        first_safe = int(np.argmin(bad))
        growing[first_safe:] = bad[first_safe + 1:]  # once out, out for good
    return int(np.argmax(growing)) + 1 if np.any(growing) else (len(bad) - 1 if bad[-1] else None)
