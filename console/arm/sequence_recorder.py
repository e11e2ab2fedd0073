"""Recording a sequence from the operator's moves: step by step, or live from a held jog key.

The pose file's format and store are console/arm/poses.py; this is the one rule about what a live sample
becomes. Live recording samples on change, and folds a move that goes on in the same direction into the last
step, so a long jog becomes one step and playback does not stop every few degrees.

PURE: numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from console.arm.poses import SequenceStep, normalise_name

__all__ = ["SequenceRecorder"]


class SequenceRecorder:
    """Builds a sequence while the operator works: step by step, or live from jogging.

    Live recording samples on change: a new step when the arm has moved more than ``min_change_deg`` since
    the last step; while it keeps moving the same way (the same joints, the same directions: a held jog
    key), the last step is moved along instead of adding another, so a long jog becomes one step and
    playback does not stop every few degrees.
    """

    def __init__(self, min_change_deg: float = 2.0) -> None:
        self.min_change_deg = min_change_deg
        self._steps: list[SequenceStep] = []

    @property
    def steps(self) -> list[SequenceStep]:
        return list(self._steps)

    def add(self, joints: Sequence[float], pause_s: float = 0.0) -> int:
        """Append the current pose as a step (the "record step" command); returns the step count."""
        self._steps.append(SequenceStep(joints=tuple(float(v) for v in joints), pause_s=pause_s))
        return len(self._steps)

    def add_pose(self, name: str, pause_s: float = 0.0) -> int:
        self._steps.append(SequenceStep(pose=normalise_name(name), pause_s=pause_s))
        return len(self._steps)

    def sample(self, joints: Sequence[float]) -> bool:
        """Feed the live pose (call on every change); returns True when the recording changed."""
        q = np.asarray(joints, dtype=float)
        if not self._steps or self._steps[-1].joints is None:
            self.add(q)
            return True
        last = np.array(self._steps[-1].joints)
        move = q - last
        if np.max(np.abs(move)) < self.min_change_deg:
            return False
        if len(self._steps) >= 2 and self._steps[-2].joints is not None:
            before = last - np.array(self._steps[-2].joints)
            if _same_direction(before, move):
                self._steps[-1] = SequenceStep(joints=tuple(q))
                return True
        self.add(q)
        return True


def _same_direction(a: np.ndarray, b: np.ndarray) -> bool:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return False
    return bool(np.dot(a, b) / (na * nb) > 0.999)
