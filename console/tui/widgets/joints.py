"""Joints panel: angle, target, pulse and a limit bar per joint, then the fingertip pose."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from console.tui.widgets.panel import StatePanel
from console.tui.widgets.render import limit_bar, signed

JOINT_LABELS = {
    "base": "base",
    "shoulder": "shoulder",
    "elbow": "elbow",
    "wrist": "wrist",
    "wrist_rotate": "w.rotate",
    "gripper": "gripper",
}


class JointsPanel(StatePanel):
    """``limits`` are the model's (name, min_deg, max_deg) per joint, in JOINTS order."""

    def __init__(self, limits: Sequence[tuple[str, float, float]], *, id: str | None = "joints") -> None:
        super().__init__("Joints   deg → target   µs", id=id)
        self.limits = tuple(limits)

    def render_markup(self, state: Any, width: int) -> str:
        lines = []
        bar_width = max(4, width - 29)
        for index, (name, low, high) in enumerate(self.limits):
            angle = state.joints[index]
            target = state.targets[index]
            pulse = state.pulses_us.get(name)
            pulse_text = f"{pulse:>4d}" if pulse is not None else "   —"
            moving = "→" if abs(target - angle) > 0.05 else " "
            lines.append(
                f"{JOINT_LABELS.get(name, name)[:8]:<8} {signed(angle)}{moving}{signed(target)} "
                f"{pulse_text} {limit_bar(angle, target, low, high, bar_width)}"
            )
        tip = state.tip
        lines.append(
            f"[$arm-muted]tip[/] ({tip.x:.1f}, {tip.y:.1f}, {tip.z:.1f}) mm  [$arm-muted]pitch[/] {tip.pitch:+.0f}°"
        )
        return "\n".join(lines)
