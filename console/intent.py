"""What the user wants, in the one shape every layer shares: ``Intent`` or ``Rejection``.

The grammar produces them, the intent parser returns them, the arm planner
consumes them and the engine reports them. They live in this leaf module,
standard library only, so that the planner (pure arm core) and the grammar can
both depend on the shape without depending on each other or on the parser.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Intent:
    """A command the planner can act on. ``slots`` follow the canonical names in ``grammar.CANONICAL_SLOTS``."""

    name: str
    slots: dict[str, Any] = field(default_factory=dict)
    confidence: float = 1.0
    text: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"type": "intent", "name": self.name, "slots": dict(self.slots),
                "confidence": self.confidence, "text": self.text}


@dataclass(frozen=True)
class Rejection:
    """Text that is not a command; ``reason`` is one sentence for the user."""

    text: str
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"type": "rejected", "text": self.text, "reason": self.reason}
