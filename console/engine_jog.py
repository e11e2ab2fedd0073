"""Hold-to-jog for the engine: stream setpoints toward a target that grows while a key is held.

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

ARRIVED_DEG = 1e-3


class JogTracker:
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


def duration_estimate(start: Sequence[float], target: Sequence[float], speed: np.ndarray, accel: Any) -> float:
    """Rough time a jog takes (for progress and tests): the slowest joint's trapezoid."""
    d = np.abs(np.asarray(target, dtype=float) - np.asarray(start, dtype=float))
    a = np.asarray(accel, dtype=float)
    v = np.asarray(speed, dtype=float)
    ramp = v * v / a
    t = np.where(d < ramp, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(np.max(t)) if t.size else 0.0


__all__ = ["JogTracker", "duration_estimate"]
