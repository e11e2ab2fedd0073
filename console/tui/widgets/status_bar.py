"""The top line: link, motion, speed, jog step, and the E-STOP banner when latched."""

from __future__ import annotations

from typing import Any

from textual.markup import escape

from console.tui.widgets.panel import MarkupLine


class StatusBar(MarkupLine):
    DEFAULT_CSS = """
    StatusBar { height: 1; width: 1fr; }
    """

    def show(self, state: Any, step_text: str, replay_text: str | None = None) -> None:
        if replay_text is not None:  # a recorded session: what it is and where in it, never "ready"
            self.set_class(False, "estopped")
            estop = "  [b]E-STOP latched[/b]" if state.estopped else ""
            moving = "  ▶ moving" if state.moving else ""
            self.set_markup(f"[b]⏵ REPLAY[/b] read-only  {escape(replay_text)}{moving}{estop}")
            return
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
