"""A yes/no dialog: the engine's "are you sure?" for risky plans, and the pose editor's delete.

For an engine confirmation the dialog also watches the engine: when the
question is answered another way (the operator said "yes", or it timed out)
the dialog closes itself with ``None`` so the screen never shows a stale question.
"""

from __future__ import annotations

import time
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.content import Content
from textual.markup import escape
from textual.screen import ModalScreen
from textual.widgets import Button, Static


class ConfirmScreen(ModalScreen[bool | None]):
    BINDINGS = [
        Binding("y,enter", "answer(True)", "Yes", show=True),
        Binding("n,escape", "answer(False)", "No", show=True),
    ]

    def __init__(self, question: str, timeout_s: float | None = None, *, watch_engine: bool = True) -> None:
        super().__init__(classes="dialog")
        self.question = question
        self.timeout_s = timeout_s
        self.watch_engine = watch_engine
        self._opened = time.monotonic()
        self._answered = False

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Static(Content.from_markup(f"[b]{escape(self.question)}[/b]"), id="question")
            yield Static("", id="countdown")
            with Horizontal(id="buttons"):
                yield Button("Yes (y)", id="yes", variant="warning")
                yield Button("No (n)", id="no", variant="primary")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()
        self.set_interval(0.2, self._tick)
        self._tick()

    def _tick(self) -> None:
        engine: Any = getattr(self.app, "engine", None)
        if self._answered:
            return
        if self.watch_engine and engine is not None and engine.state.pending_confirmation is None:
            self._close(None)
            return
        if self.timeout_s is not None:
            left = max(0.0, self.timeout_s - (time.monotonic() - self._opened))
            self.query_one("#countdown", Static).update(f"cancelled in {left:.0f} s without an answer")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self._close(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self._close(yes)

    def _close(self, answer: bool | None) -> None:
        """Dismiss once: an answer and the engine's own "answered" tick can both arrive before the pop."""
        if not self._answered:
            self._answered = True
            self.dismiss(answer)
