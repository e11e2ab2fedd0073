"""Hold-to-jog for the engine: stream setpoints toward a target that grows while a key is held.

Two trackers share one streaming loop: ``JogTracker`` moves joints, ``TipTracker`` moves the fingertip in
a straight line (closed-form IK at every frame, about a microsecond) keeping the gripper's pitch and roll.

Part of the engine (split out of engine.py). Why not a planned trajectory per key press: a terminal's
autorepeat sends a press every 30-50 ms, and a min-jerk move restarted from rest at every press only
crawls (about 6 % of a step before the next press replaces it). Instead one tracker runs for the whole
hold: each frame it moves every joint toward the target with a velocity that respects the joint's speed
and acceleration limits and decelerates so as to stop on the target (v = min(v_max, sqrt(2 a d))).
New presses only move the target. Releasing the key (the TUI's deadman) calls ``halt``, which cancels
the tracker and holds where the arm is.

Every sample is checked against the joint limits and the table (``safety.check_joints``) before it is
sent: a joint-space path between two safe poses can still sweep the elbow into the table.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from console.arm import kinematics
from console.arm.model import ArmModel

ARRIVED_DEG = 1e-3
ARRIVED_MM = 1e-3
#: Fingertip jog speed and acceleration at 100 % speed (scaled like the joint limits).
TIP_SPEED_MM_S = 120.0
TIP_ACCEL_MM_S2 = 600.0


class _Streamer:
    """One setpoint per ``dt`` on absolute deadlines until ``step()`` says there is nothing more to send."""

    dt: float
    problem: str | None = None

    def step(self) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    async def run(self) -> bool:
        """Until arrived (True) or a sample would be unsafe (False, ``problem`` says why)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time()
        while self.step():
            deadline += self.dt
            delay = deadline - loop.time()
            if delay < -self.dt:  # the loop stalled: resynchronize rather than bursting frames
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))
        return self.problem is None


class JogTracker(_Streamer):
    """Streams ``send(joints)`` every ``dt`` until the joints reach ``target`` at rest."""

    def __init__(
        self,
        start: Sequence[float],
        target: Sequence[float],
        speed: np.ndarray,
        accel: np.ndarray,
        dt: float,
        send: Callable[[np.ndarray], None],
        check: Callable[[np.ndarray], list[str]],
    ) -> None:
        self.q = np.asarray(start, dtype=float).copy()
        self.target = np.asarray(target, dtype=float).copy()
        self.v = np.zeros_like(self.q)
        self.speed = np.asarray(speed, dtype=float)
        self.accel = np.asarray(accel, dtype=float)
        self.dt = dt
        self.send = send
        self.check = check
        self.problem: str | None = None

    def retarget(self, target: Sequence[float]) -> None:
        self.target = np.asarray(target, dtype=float).copy()

    def step(self) -> bool:
        """Advance one frame; returns False once arrived (nothing more to send)."""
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
        problems = self.check(q_next)
        if problems:
            self.problem = "; ".join(problems)
            return False
        self.q = q_next
        self.send(self.q)
        return True

def duration_estimate(start: Sequence[float], target: Sequence[float], speed: np.ndarray, accel: Any) -> float:
    """Rough time a jog takes (for progress and tests): the slowest joint's trapezoid."""
    d = np.abs(np.asarray(target, dtype=float) - np.asarray(start, dtype=float))
    a = np.asarray(accel, dtype=float)
    v = np.asarray(speed, dtype=float)
    ramp = v * v / a
    t = np.where(d < ramp, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(np.max(t)) if t.size else 0.0


class TipTracker(_Streamer):
    """Streams a straight fingertip line toward ``target`` (x, y, z mm), pitch and roll held.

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
        send: Callable[[np.ndarray], None],
        check: Callable[[np.ndarray], list[str]],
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
        self.send = send
        self.check = check
        self.problem = None

    def retarget(self, target: Sequence[float]) -> None:
        self.target = np.asarray(target, dtype=float).copy()

    def solve(self, point: np.ndarray) -> np.ndarray:
        """Joints for a fingertip point at the held pitch and roll; raises kinematics.Rejected."""
        q5 = kinematics.inverse(self.model, *point, self.pitch, self.roll, previous_base=float(self.q[0]))
        return np.concatenate([q5, self.q[5:]])

    def step(self) -> bool:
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
        problems = self.check(q_next)
        if problems:
            self.problem = "; ".join(problems)
            return False
        self.q, self.p = q_next, self.p + move
        self.send(self.q)
        return True


__all__ = ["JogTracker", "TipTracker", "duration_estimate"]
