"""Events: what the engine tells its listeners (the TUI, the headless printer, tests).

The engine publishes one stream of small, JSON-friendly events rather than
letting views poll its internals: a view that misses nothing can be a log, a
test can assert on the exact sequence, and the headless mode is just a printer.

Every event has a ``type`` and a time ``t`` (seconds, ``time.monotonic()``);
``data`` holds the type's fields. The types and their fields are listed in
``EVENT_FIELDS`` (the contract in docs/ARCHITECTURE.md and docs/engine.md).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)

# type -> the fields its ``data`` carries (documentation and a test oracle; extra fields are allowed).
EVENT_FIELDS: dict[str, tuple[str, ...]] = {
    "transcript": ("kind", "text", "confidence"),
    "intent": ("name", "slots", "confidence", "source"),
    "rejected": ("text", "reason", "source"),
    "plan": ("description", "steps"),
    "progress": ("label", "fraction"),
    "frame": ("pulses_us",),
    "state": ("joints", "pulses_us", "tip", "moving", "estopped"),
    "link": ("state", "stats"),
    "estop": ("source",),
    "resume": ("source",),
    "stopped": ("source",),
    "confirm": ("reason", "timeout_s"),
    "confirmed": ("answer",),
    "listening": ("mode", "available", "reason"),
    "level": ("dbfs",),
    "done": ("text", "ok"),
    "error": ("message",),
}


@dataclass(frozen=True, slots=True)
class Event:
    """One thing that happened. Immutable so one instance can go to every listener."""

    type: str
    t: float
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def now(cls, type_: str, **data: Any) -> Event:
        return cls(type_, time.monotonic(), data)

    def to_json(self) -> dict[str, Any]:
        """Flat dict for one JSON line: ``{"type", "t", **data}`` (data cannot shadow type or t)."""
        out: dict[str, Any] = dict(self.data)
        out["type"] = self.type
        out["t"] = round(self.t, 6)
        return {"type": out.pop("type"), "t": out.pop("t"), **out}


Listener = Callable[[Event], None]


class EventBus:
    """Synchronous fan-out on the engine's loop.

    Listeners run inline, in subscription order, so they must be quick (a TUI
    posts a message, a printer writes a line). A listener that raises is logged
    and kept: one broken view must not silence the others or the engine.
    """

    def __init__(self) -> None:
        self._listeners: list[Listener] = []

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        self._listeners.append(listener)

        def unsubscribe() -> None:
            if listener in self._listeners:
                self._listeners.remove(listener)

        return unsubscribe

    def publish(self, event: Event) -> None:
        for listener in tuple(self._listeners):
            try:
                listener(event)
            except Exception:  # noqa: BLE001 - a view's bug must not stop the arm's engine
                log.exception("event listener %r failed on %s", listener, event.type)
