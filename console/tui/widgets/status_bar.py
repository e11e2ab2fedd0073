"""The top line: link, motion, speed, jog step, and the E-STOP banner when latched."""

from __future__ import annotations

from typing import Any

from textual.markup import escape

from console.tui.widgets.panel import MarkupLine


def why_motion_is_disabled(state: Any) -> str | None:
    """The reason motion keys are disabled right now, or None when the arm may move."""
    if state is None:
        return "the engine has not started"
    if state.estopped:
        return "E-STOP is latched: press ctrl+r (or say 'resume') to resume"
    if not state.link.up:
        return f"the link is {state.link.state}: press k to connect or P to choose a port"
    return None


class StatusBar(MarkupLine):
    DEFAULT_CSS = """
    StatusBar { height: 1; width: 1fr; }
    """

    def show(self, state: Any, step_text: str) -> None:
        self.set_class(bool(state.estopped), "estopped")
        if state.estopped:
            head = "[b] ■ E-STOP ■ [/b] motion locked: ctrl+r resumes  "
        elif state.moving:
            head = "[$arm-target]▶ moving[/]  "
        else:
            head = "[$arm-ok]■ ready[/]  " if state.link.up else "[$arm-rejected]■ no link[/]  "
        holding = " holding" if state.holding else ""
        text = (f"{head}speed {state.speed_percent}%  step {escape(step_text)}  "
                f"listen {escape(state.listening)}{holding}")
        self.set_markup(text)
