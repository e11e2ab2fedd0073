"""What the arm will do for one command: a ``Plan`` of labelled steps, and the builder that chains them.

Why its own module: the planner (intents -> plans) and the named actions (pick, dance, ...) both build
plans, and the executor only runs them; holding the plan's shape here lets all three import it without
importing each other. ``console.arm.planner`` re-exports ``Plan`` and ``PlanStep``: they are the planner's
output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from console.arm import motion
from console.arm.kinematics import Rejected
from console.arm.model import JOINTS, ArmModel
from console.arm.motion import MotionLimits, Trajectory

GRIPPER = JOINTS.index("gripper")


@dataclass(frozen=True)
class PlanStep:
    """One labelled piece of a plan ("approach above", "close gripper"): what progress events name."""

    label: str
    trajectory: Trajectory


@dataclass
class Plan:
    """Everything the arm will do for one command, already checked.

    ``description`` is a short sentence for people (and the spoken reply): "moving to pose two".
    ``needs_confirmation`` is None or the question to ask first (see planner.needs_confirmation).
    ``holding_after`` tells the engine whether the gripper holds something afterwards (None: unchanged).
    ``loop_steps`` play after ``steps`` again and again until stopped (a sequence looping "forever").
    """

    steps: list[PlanStep]
    description: str
    needs_confirmation: str | None = None
    holding_after: bool | None = None
    loop_steps: list[PlanStep] = field(default_factory=list)

    @property
    def goal(self) -> np.ndarray:
        last = self.loop_steps or self.steps
        return last[-1].trajectory.goal

    @property
    def duration(self) -> float:
        """Seconds for one pass (``steps`` only; loops come on top)."""
        return float(sum(s.trajectory.duration for s in self.steps))

    def all_steps(self) -> list[PlanStep]:
        return list(self.steps) + list(self.loop_steps)

    def summary(self) -> dict[str, object]:
        """JSON-friendly view for the engine's ``plan`` event."""
        return {
            "description": self.description,
            "steps": [{"label": s.label, "duration_s": round(s.trajectory.duration, 3)} for s in self.steps],
            "loops": bool(self.loop_steps),
            "duration_s": round(self.duration, 3),
            "needs_confirmation": self.needs_confirmation,
        }


class PlanBuilder:
    """Chains primitives from the arm's current joints; each call appends a step and moves the cursor."""

    def __init__(self, model: ArmModel, limits: MotionLimits, start: Sequence[float]) -> None:
        self.model = model
        self.limits = limits
        self.joints = np.asarray(start, dtype=float).copy()
        self.steps: list[PlanStep] = []

    def _add(self, label: str, traj: Trajectory) -> PlanBuilder:
        self.steps.append(PlanStep(label, traj))
        self.joints = traj.goal.copy()
        return self

    def move_joints(self, label: str, goal: Sequence[float]) -> PlanBuilder:
        return self._add(label, motion.joint_move(self.model, self.limits, self.joints, goal))

    def move_joints_clear(self, label: str, goal: Sequence[float]) -> PlanBuilder:
        """Joint move to ``goal``; if the straight joint-space path would sweep through the table, go by way
        of the home pose (high and central) instead, keeping the gripper as it is.

        Why: two poses low over the table are often both safe while the line between them in joint space is
        not (the fingertip dips as the shoulder and elbow trade places). Refusing those moves would make
        "go to pose tray" fail for no reason the operator can see.
        """
        try:
            return self.move_joints(label, goal)
        except Rejected as direct:
            if direct.code != "below_table":
                raise
            via = np.array(self.model.home, dtype=float)
            via[GRIPPER] = self.joints[GRIPPER]
            try:
                first = motion.joint_move(self.model, self.limits, self.joints, via)
                second = motion.joint_move(self.model, self.limits, via, goal)
            except Rejected:
                raise direct from None
            self._add(f"{label}: lift clear", first)
            return self._add(label, second)

    def nudge(self, label: str, **deltas: float) -> PlanBuilder:
        """Joint move by relative degrees, by joint name: ``nudge("look left", base=30)``."""
        goal = self.joints.copy()
        for name, delta in deltas.items():
            goal[JOINTS.index(name)] += delta
        return self.move_joints(label, goal)

    def line(self, label: str, tip: Sequence[float]) -> PlanBuilder:
        """Straight fingertip line to (x, y, z[, pitch[, roll]])."""
        return self._add(label, motion.cartesian_line(self.model, self.limits, self.joints, tip))

    def gripper(self, label: str, angle: float) -> PlanBuilder:
        goal = self.joints.copy()
        goal[GRIPPER] = angle
        return self.move_joints(label, goal)

    def pause(self, label: str, seconds: float) -> PlanBuilder:
        return self._add(label, motion.hold(self.joints, seconds))

    def plan(self, description: str, holding_after: bool | None = None) -> Plan:
        return Plan(list(self.steps), description, holding_after=holding_after)
