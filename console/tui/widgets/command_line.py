"""The command line: type a command as it would be spoken; the engine parses it with the voice grammar.

For machines without a microphone (typical over SSH). Up/down recall history.
Escape leaves the line so the jog keys work again (letters typed here never
jog the arm, because jog keys are ordinary bindings and the Input eats them).
"""

from __future__ import annotations

from textual.binding import Binding
from textual.widgets import Input


class CommandLine(Input):
    BINDINGS = [
        Binding("up", "history(-1)", "previous", show=False),
        Binding("down", "history(1)", "next", show=False),
        Binding("escape", "leave", "leave the command line", show=False),
    ]

    def __init__(self, *, id: str | None = "command") -> None:
        super().__init__(placeholder="type a command as spoken, e.g. “open the gripper” (: to focus, Esc to leave)",
                         id=id)
        self.history: list[str] = []
        self._recall = 0

    def remember(self, text: str) -> None:
        if text and (not self.history or self.history[-1] != text):
            self.history.append(text)
        self._recall = len(self.history)

    def action_history(self, step: int) -> None:
        if not self.history:
            return
        self._recall = min(len(self.history), max(0, self._recall + step))
        self.value = self.history[self._recall] if self._recall < len(self.history) else ""
        self.cursor_position = len(self.value)

    def action_leave(self) -> None:
        self.screen.set_focus(None)
