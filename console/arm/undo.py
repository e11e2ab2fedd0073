"""Where the arm was before each motion: what "undo" goes back to.

Why a bounded history of poses rather than inverse motions: the arm has no sensors, so the only truth is the
pose the board held before a motion began; going back to it is an ordinary checked joint move (planned and
checked like any other), whatever the motion was (a plan, a held key, a sequence). A held key is one entry
(presses that join a moving key do not start a new motion), and undo itself adds none.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

#: How many motions back "undo" can go.
UNDO_DEPTH = 20


@dataclass(frozen=True)
class Before:
    """The pose (all six joints, the gripper's opening too) and the holding state before one motion."""

    joints: tuple[float, ...]
    holding: bool
    label: str


class MotionHistory:
    """The last UNDO_DEPTH poses before a motion, newest last."""

    def __init__(self, depth: int = UNDO_DEPTH) -> None:
        self._entries: deque[Before] = deque(maxlen=depth)

    def __len__(self) -> int:
        return len(self._entries)

    def remember(self, joints: Sequence[float], holding: bool, label: str) -> None:
        """A motion is about to start from ``joints``; a start where the last one was adds nothing."""
        entry = Before(tuple(float(q) for q in joints), bool(holding), label)
        last = self.last()
        if last is not None and last.joints == entry.joints and last.holding == entry.holding:
            return
        self._entries.append(entry)

    def last(self) -> Before | None:
        return self._entries[-1] if self._entries else None

    def forget_last(self) -> None:
        """The arm is back where the newest entry says: undo once more goes one further back."""
        if self._entries:
            self._entries.pop()
