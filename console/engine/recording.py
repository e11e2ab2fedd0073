"""Recording a sequence while the operator works: step by step ("add step"), or live from every move.

Why a separate piece: the recorder's rules (what a step is, when a live sample becomes a new step, what
happens to a recording that cannot be saved) are about sequences, not about running the arm. The engine
only tells it where the arm is; this module owns the one recording in progress and saves it through the
PoseStore, whose checks (names, joint limits, the table) apply to recorded steps as to typed ones.

Decisions:
* One recording at a time: starting another while one runs is refused (the first would be lost).
* A recording that cannot be saved (no steps, a step the store refuses) stays open with its steps, so
  nothing recorded is lost: the operator can add a step, or cancel it explicitly.
* Live mode starts with the current pose as step one and then samples on change: where each motion
  (a held jog key, a voice move, a key action alike) ended, when that is more than ``min_change_deg``
  from the last step. Sampling ends of motions, not every setpoint, makes a held jog one step however
  its speed ramps, and ``SequenceRecorder.sample`` also folds two moves in the same direction into one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from console.arm.poses import PoseStore, check_name
from console.arm.sequence_recorder import SequenceRecorder
from console.errors import UserError

__all__ = ["Recording", "RecordingError", "SequenceRecording"]


class RecordingError(UserError):
    """A recording command that does not apply now; ``str()`` is the reason shown to the operator."""


@dataclass
class Recording:
    """The sequence being recorded."""

    name: str
    live: bool
    recorder: SequenceRecorder = field(default_factory=SequenceRecorder)

    @property
    def step_count(self) -> int:
        return len(self.recorder.steps)

    def view(self) -> dict[str, Any]:
        """What the state and the `recording` events show: ``{"name", "steps", "live"}``."""
        return {"name": self.name, "steps": self.step_count, "live": self.live}


class SequenceRecording:
    """Owns the recording in progress; saves finished recordings into the pose store."""

    def __init__(self, poses: PoseStore | None, min_change_deg: float = 2.0) -> None:
        self._poses = poses
        self._min_change_deg = min_change_deg
        self.active: Recording | None = None

    def view(self) -> dict[str, Any] | None:
        return self.active.view() if self.active is not None else None

    def start(self, name: str, live: bool, joints: Sequence[float]) -> Recording:
        """Begin recording ``name``. Live recordings take the current pose as their first step."""
        if self._poses is None:
            raise RecordingError("the pose store is not available: nothing can be recorded")
        if self.active is not None:
            raise RecordingError(f"already recording '{self.active.name}': say save the sequence or "
                                 f"cancel the recording first")
        clean = check_name(name)
        self.active = Recording(clean, live, SequenceRecorder(self._min_change_deg))
        if live:
            self.active.recorder.add(joints)
        return self.active

    def add_step(self, joints: Sequence[float]) -> Recording:
        """The "add step" command: the current pose becomes the next step."""
        recording = self._require()
        recording.recorder.add(joints)
        return recording

    def sample(self, joints: Sequence[float]) -> bool:
        """A motion ended here: in live mode it may add or extend a step. True when the recording changed."""
        if self.active is None or not self.active.live:
            return False
        return self.active.recorder.sample(joints)

    def save(self) -> tuple[str, int]:
        """Save the recording as a sequence and close it; returns (stored name, step count).

        Raises RecordingError (nothing recorded) or the store's PoseError (a step it refuses); the
        recording then stays open, so nothing is lost.
        """
        recording = self._require()
        steps = recording.recorder.steps
        if not steps:
            raise RecordingError(f"the recording '{recording.name}' has no steps yet: say add step first")
        assert self._poses is not None  # start() checked
        stored = self._poses.save_sequence(recording.name, steps)
        self.active = None
        return stored, len(steps)

    def cancel(self) -> Recording:
        """Throw the recording away."""
        recording = self._require()
        self.active = None
        return recording

    def _require(self) -> Recording:
        if self.active is None:
            raise RecordingError("not recording: say record sequence and a name first")
        return self.active
