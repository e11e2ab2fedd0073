"""Hold-to-jog trackers: where the arm should be at the next frame while a key is held (pure).

Two trackers: ``JogTracker`` moves joints, ``TipTracker`` moves the fingertip in a straight line
(closed-form IK at every frame, about a microsecond) keeping the gripper's pitch and roll.

Why not a planned trajectory per key press: a terminal's autorepeat sends a press every 30-50 ms, and a
min-jerk move restarted from rest at every press only crawls (about 6 % of a step before the next press
replaces it). Instead one tracker runs for the whole hold: each frame it moves every joint toward the target
with a velocity that respects the joint's speed and acceleration limits and decelerates so as to stop on the
target (v = min(v_max, sqrt(2 a d))). New presses only move the target (``retarget``). Releasing the key
(the TUI's deadman) halts the motion.

The trackers only compute: ``step()`` advances one frame and says whether there is anything to send. Timing
and sending are the executor's (``console.execution``), which runs a tracker on the same streamer thread as
every planned motion, so a held key and a plan keep one schedule and one lateness rule.

Every sample is checked against the joint limits and the table (``safety.check_joints``) before it is
accepted: a joint-space path between two safe poses can still sweep the elbow into the table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from console.arm import kinematics, safety
from console.arm.model import ArmModel

ARRIVED_DEG = 1e-3
ARRIVED_MM = 1e-3
#: Fingertip jog speed and acceleration at 100 % speed (scaled like the joint limits).
TIP_SPEED_MM_S = 120.0
TIP_ACCEL_MM_S2 = 600.0


class JogTracker:
    """Moves the joints toward ``target`` one ``dt`` at a time, until they reach it at rest.

    ``q`` is the last accepted sample; ``problem`` says why the tracker ended early (an unsafe sample).
    """

    def __init__(
        self,
        model: ArmModel,
        start: Sequence[float],
        target: Sequence[float],
        speed: np.ndarray,
        accel: np.ndarray,
        dt: float,
    ) -> None:
        self.model = model
        self.q = np.asarray(start, dtype=float).copy()
        self.target = np.asarray(target, dtype=float).copy()
        self.v = np.zeros_like(self.q)
        self.speed = np.asarray(speed, dtype=float)
        self.accel = np.asarray(accel, dtype=float)
        self.dt = dt
        self.problem: str | None = None

    def retarget(self, target: Sequence[float]) -> None:
        self.target = np.asarray(target, dtype=float).copy()

    def step(self) -> bool:
        """Advance one frame; False once arrived (nothing more to send) or unsafe (``problem`` says why)."""
        error = self.target - self.q
        if np.all(np.abs(error) < ARRIVED_DEG) and np.all(np.abs(self.v) < ARRIVED_DEG):
            return False
        wanted = np.sign(error) * np.minimum(self.speed, np.sqrt(2.0 * self.accel * np.abs(error)))
        change = np.clip(wanted - self.v, -self.accel * self.dt, self.accel * self.dt)
        self.v = self.v + change
        move = self.v * self.dt
        # Never pass the target: land on it and stop that joint.
        overshoot = (np.abs(move) >= np.abs(error)) & (np.sign(move) == np.sign(error)) | (np.abs(error) < ARRIVED_DEG)
        move = np.where(overshoot, error, move)
        self.v = np.where(overshoot, 0.0, self.v)
        q_next = self.q + move
        self.problem = unsafe(self.model, q_next)
        if self.problem:
            return False
        self.q = q_next
        return True


def unsafe(model: ArmModel, joints: np.ndarray) -> str | None:
    """Why a sample must not be sent (limits, table), or None when it is safe."""
    problems = safety.check_joints(model, list(joints))
    return "; ".join(problems) if problems else None


def duration_estimate(start: Sequence[float], target: Sequence[float], speed: np.ndarray, accel: Any) -> float:
    """Rough time a jog takes (for progress and tests): the slowest joint's trapezoid."""
    d = np.abs(np.asarray(target, dtype=float) - np.asarray(start, dtype=float))
    a = np.asarray(accel, dtype=float)
    v = np.asarray(speed, dtype=float)
    ramp = v * v / a
    t = np.where(d < ramp, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(np.max(t)) if t.size else 0.0


class TipTracker:
    """Moves the fingertip along a straight line toward ``target`` (x, y, z mm), pitch and roll held.

    The tip moves with a speed/acceleration profile like JogTracker's; each frame's point is solved with
    the closed-form IK. Where the line maps to joint speeds beyond the limits (near a singularity) the
    step is shortened to fit; a point the arm cannot reach, or an unsafe pose, ends the jog with the reason.
    """

    def __init__(
        self,
        model: ArmModel,
        start_joints: Sequence[float],
        target: Sequence[float],
        speed_scale: float,
        joint_speed: np.ndarray,
        dt: float,
    ) -> None:
        self.model = model
        self.q = np.asarray(start_joints, dtype=float).copy()
        tip = kinematics.forward(model, self.q)
        self.p = np.array([tip.x, tip.y, tip.z])
        self.pitch, self.roll = tip.pitch, float(self.q[4])
        self.target = np.asarray(target, dtype=float).copy()
        self.v = np.zeros(3)
        self.speed = TIP_SPEED_MM_S * speed_scale
        self.accel = TIP_ACCEL_MM_S2 * speed_scale**2
        self.joint_step = np.asarray(joint_speed, dtype=float) * dt
        self.dt = dt
        self.problem: str | None = None

    def retarget(self, target: Sequence[float]) -> None:
        self.target = np.asarray(target, dtype=float).copy()

    def solve(self, point: np.ndarray) -> np.ndarray:
        """Joints for a fingertip point at the held pitch and roll; raises kinematics.Rejected."""
        q5 = kinematics.inverse(self.model, *point, self.pitch, self.roll, previous_base=float(self.q[0]))
        return np.concatenate([q5, self.q[5:]])

    def step(self) -> bool:
        """Advance one frame; False once arrived, or when the next point is unreachable or unsafe."""
        error = self.target - self.p
        distance = float(np.linalg.norm(error))
        if distance < ARRIVED_MM and float(np.linalg.norm(self.v)) < ARRIVED_MM:
            return False
        direction = error / distance if distance > 0 else np.zeros(3)
        wanted = direction * min(self.speed, (2.0 * self.accel * distance) ** 0.5)
        change = wanted - self.v
        size = float(np.linalg.norm(change))
        if size > self.accel * self.dt:
            change *= self.accel * self.dt / size
        self.v = self.v + change
        move = self.v * self.dt
        if float(np.linalg.norm(move)) >= distance:
            move, self.v = error, np.zeros(3)
        try:
            q_next = self.solve(self.p + move)
            ratio = float(np.max(np.abs(q_next - self.q) / self.joint_step))
            if ratio > 1.0:  # near a singularity: slow down to what the joints can do
                move, self.v = move / ratio, self.v / ratio
                q_next = self.solve(self.p + move)
        except kinematics.Rejected as err:
            self.problem = err.message
            return False
        self.problem = unsafe(self.model, q_next)
        if self.problem:
            return False
        self.q, self.p = q_next, self.p + move
        return True


__all__ = ["JogTracker", "TipTracker", "duration_estimate", "unsafe"]
