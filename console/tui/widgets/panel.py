"""The base of every state panel: holds the latest ArmState and re-renders on demand.

Why a pull model: the engine may change the state hundreds of times a second
(frames at 50 Hz, audio levels, link statistics). The app refreshes panels at
most ~25 times a second from a timer, and each panel renders what the state
says *now*, so bursts coalesce into one repaint and no update is queued twice.
A panel whose text did not change is not repainted at all, and none of them
asks for a new layout (their sizes are fixed by the stylesheet).
"""

from __future__ import annotations

from typing import Any

from textual.content import Content
from textual.widget import Widget


class StatePanel(Widget):
    """A bordered panel that renders ``self.state`` with ``render_markup``."""

    DEFAULT_CSS = """
    StatePanel { height: auto; }
    """

    def __init__(self, title: str, *, id: str | None = None) -> None:
        super().__init__(id=id, classes="panel")
        self.border_title = title
        self.state: Any = None
        self._markup = "[$arm-muted]waiting for the engine…[/]"
        self._width = -1  # the width the markup was made for

    def show(self, state: Any) -> None:
        """Re-render only when the text would change: most ticks change one panel, not all of them."""
        self.state = state
        width = self.content_size.width
        markup = self.render_markup(state, width)
        if markup != self._markup:
            self._markup, self._width = markup, width
            self.refresh()

    def render(self) -> Content:
        width = self.content_size.width
        if self.state is not None and width != self._width:  # resized since (or shown before layout)
            self._markup, self._width = self.render_markup(self.state, width), width
        return Content.from_markup(self._markup)

    def render_markup(self, state: Any, width: int) -> str:  # pragma: no cover - abstract
        raise NotImplementedError


class MarkupLine(Widget):
    """Text that changes often, repainted without a new layout (``Static.update`` asks for one each time).

    Its height comes from the stylesheet, so changing the text never moves anything else.
    """

    def __init__(self, markup: str = "", *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self._markup = markup

    def set_markup(self, markup: str) -> None:
        if markup != self._markup:
            self._markup = markup
            self.refresh()

    def render(self) -> Content:
        return Content.from_markup(self._markup)
