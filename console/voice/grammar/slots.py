"""The slot contract: which intents exist, which slots each carries, which values those may take.

The planner, the engine and outside checks (tests, scripts reading ``--json``)
rely on these names exactly, while grammar files are written by users. So the
contract is stated once, here, as data, and every sentence of every grammar
file is checked against it when it loads: a user's sentence that would give
``jog`` without a ``degrees`` slot is refused with the file and line, instead
of reaching the planner. Intents that are not listed are the user's own and
are not checked.

PURE: standard library only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")

#: The canonical directions a ``jog`` may have for each joint (the planner maps them to signs).
JOG_DIRECTIONS: dict[str, tuple[str, ...]] = {
    "base": ("left", "right"),
    "shoulder": ("up", "down"),
    "elbow": ("up", "down"),
    "wrist": ("up", "down"),
    "wrist_rotate": ("clockwise", "counterclockwise"),
    "gripper": ("open", "close"),
}

#: Canonical intents: the slot sets each may carry (outside checks rely on these exactly).
CANONICAL_SLOTS: dict[str, tuple[frozenset[str], ...]] = {
    name: tuple(frozenset(shape) for shape in shapes)
    for name, shapes in {
        "jog": [("joint", "direction", "degrees")],
        "move": [("direction", "mm")],
        "move_to": [("x", "y", "z"), ("x", "y", "z", "pitch")],
        "gripper": [("action",)],
        "goto_pose": [("pose",)],
        "save_pose": [("pose",)],
        "action": [("name",), ("name", "from_pose", "to_pose")],
        "speed": [("percent",), ("change",)],
        "stop": [()],
        "emergency_stop": [()],
        "resume": [()],
        "listen": [("state",)],
        "status": [()],
        "confirm": [()],
        "cancel": [()],
        "record": [("action", "sequence"), ("action",)],
        "play_sequence": [("sequence", "loops")],
        "question": [("topic",)],
        "undo": [()],
    }.items()
}

#: Slots whose values form a closed set; anything else from a grammar file is an error.
CLOSED_VALUES: dict[tuple[str, str], tuple[str, ...]] = {
    ("jog", "joint"): JOINTS,
    ("move", "direction"): ("left", "right", "forward", "back", "up", "down"),
    ("gripper", "action"): ("open", "close"),
    ("speed", "change"): ("faster", "slower", "much_faster", "much_slower"),
    ("question", "topic"): ("abilities", "holding", "pose", "speed", "heard", "link"),
    ("listen", "state"): ("on", "off"),
    ("record", "action"): ("start", "live", "step", "stop", "cancel"),
}

NUMERIC_SLOTS: dict[str, tuple[str, ...]] = {
    "jog": ("degrees",), "move": ("mm",), "move_to": ("x", "y", "z", "pitch"), "speed": ("percent",),
    "play_sequence": ("loops",),
}
TEXT_SLOTS: dict[str, tuple[str, ...]] = {
    "goto_pose": ("pose",), "save_pose": ("pose",), "action": ("name", "from_pose", "to_pose"),
    "record": ("sequence",), "play_sequence": ("sequence",), "question": ("topic",),
}

#: The order slots are listed in (JSON output, readable lines); others follow in template order.
SLOT_ORDER = ("joint", "direction", "degrees", "mm", "x", "y", "z", "pitch", "action", "pose", "name",
              "from_pose", "to_pose", "sequence", "loops", "percent", "change", "state")


def canonical_problem(intent: str, slots: Mapping[str, Any]) -> str | None:
    """Why these slots are wrong for a canonical intent, or None (unknown intents are the user's own)."""
    shapes = CANONICAL_SLOTS.get(intent)
    if shapes is None:
        return None
    if frozenset(slots) not in shapes:
        expected = " or ".join("{" + ", ".join(sorted(s)) + "}" for s in shapes)
        return f"intent {intent} needs the slots {expected}, this sentence gives {{{', '.join(sorted(slots))}}}"
    for slot, value in slots.items():
        allowed = CLOSED_VALUES.get((intent, slot))
        if allowed is not None and value not in allowed:
            return f"{intent} {slot} {value!r} is not one of {', '.join(allowed)}"
        if slot in NUMERIC_SLOTS.get(intent, ()) and (isinstance(value, bool) or not isinstance(value, int)):
            return f"{intent} {slot} must be a number, not {value!r}"
        if slot in TEXT_SLOTS.get(intent, ()) and not isinstance(value, str):
            return f"{intent} {slot} must be text, not {value!r}"
    if intent == "jog" and slots["direction"] not in JOG_DIRECTIONS[slots["joint"]]:
        return (f"jog direction {slots['direction']!r} does not fit the {slots['joint']} "
                f"(use {' or '.join(JOG_DIRECTIONS[slots['joint']])})")
    return None


def ordered_slots(slots: Mapping[str, Any]) -> dict[str, Any]:
    """Slots in SLOT_ORDER, so output reads the same whichever template matched."""
    rank = {name: index for index, name in enumerate(SLOT_ORDER)}
    return dict(sorted(slots.items(), key=lambda item: rank.get(item[0], len(rank))))
