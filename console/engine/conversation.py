"""Questions answered in words: one table of reply templates, filled from the engine's state.

Why one table: the same sentence goes to the intent panel, the event log (a ``reply`` event) and the speech
output, so it is written once, here, and a test can read what the console will say. Nothing in this module
moves the arm or writes to the link; it only reads the state the engine already publishes.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Every sentence the console says in answer to a question. ``{...}`` fields are filled by ``answer``.
REPLIES: dict[str, str] = {
    "abilities": ("I can turn each joint, move the fingertip, open and close the gripper, pick and place, "
                  "go to saved poses, play sequences, and answer questions. Say stop at any time."),
    "position": ("The fingertip is at x {x:.0f}, y {y:.0f}, z {z:.0f} centimeters, pointing {pitch}."),
    "holding_yes": "I am holding something.",
    "holding_no": "I am not holding anything.",
    "pose_match": "This is pose {name}.",
    "pose_none": "This is not a saved pose. The nearest is {name}, {off:.0f} degrees away.",
    "pose_empty": "This is not a saved pose, and no poses are saved yet.",
    "speed": "My speed is {speed} percent.",
    "heard_none": "I have not heard anything yet.",
    "heard": "I heard \u201c{text}\u201d and {outcome}.",
    "link_up": "The link is up on {port}, {board}.",
    "link_degraded": "The link is up but degraded on {port}, {board}.",
    "link_other": "The link is {state}{where}.",
}

#: A saved pose is "this pose" when no joint is further from it than this (degrees).
POSE_TOLERANCE_DEG = 2.0
#: The help list: this many example sentences per intent, the shortest first.
EXAMPLES_PER_INTENT = 2


@dataclass(frozen=True)
class Reply:
    """One answer: the sentence, the topic it answers, and for "what can you do" the list of commands."""

    text: str
    topic: str
    details: dict[str, list[str]] = field(default_factory=dict)


def answer(topic: str, engine: Any, source: str) -> Reply:
    """The reply to a question about ``topic``, from what the engine knows now."""
    state = engine.state
    if topic == "abilities":
        return Reply(REPLIES["abilities"], topic, engine.phrasebook())
    if topic == "position":
        return Reply(position_text(state.tip), topic)
    if topic == "holding":
        return Reply(REPLIES["holding_yes" if state.holding else "holding_no"], topic)
    if topic == "pose":
        return Reply(_pose_text(engine), topic)
    if topic == "speed":
        return Reply(REPLIES["speed"].format(speed=state.speed_percent), topic)
    if topic == "heard":
        return Reply(_heard_text(state, source), topic)
    if topic == "link":
        return Reply(_link_text(state.link), topic)
    raise ValueError(f"no reply for the topic {topic!r}")


def position_text(tip: Any) -> str:
    pitch = tip.pitch
    pointing = ("straight ahead" if abs(pitch) < 5 else
                f"{abs(pitch):.0f} degrees {'down' if pitch < 0 else 'up'}")
    return REPLIES["position"].format(x=tip.x / 10, y=tip.y / 10, z=tip.z / 10, pitch=pointing)


def _pose_text(engine: Any) -> str:
    poses = engine.poses
    names = poses.names() if poses is not None else []
    if not names:
        return REPLIES["pose_empty"]
    here = np.asarray(engine.state.joints[:5], dtype=float)  # the gripper's opening is not part of "where"
    off, name = min((float(np.max(np.abs(poses.get(n)[:5] - here))), n) for n in names)
    if off <= POSE_TOLERANCE_DEG:
        return REPLIES["pose_match"].format(name=name)
    return REPLIES["pose_none"].format(name=name, off=off)


def _heard_text(state: Any, source: str) -> str:
    # Asked by voice, the latest final is the question itself: the answer is about the one before it.
    final = state.earlier_final if source == "voice" else state.last_final
    if not final:
        return REPLIES["heard_none"]
    return REPLIES["heard"].format(text=final["text"], outcome=final.get("outcome") or "did nothing with it")


def _link_text(link: Any) -> str:
    if link.state in ("up", "degraded") and link.port:
        board = "the simulated arm" if link.simulated else f"a {link.board or 'board'} board"
        return REPLIES["link_up" if link.state == "up" else "link_degraded"].format(port=link.port, board=board)
    where = f" ({link.port})" if link.port else ""
    return REPLIES["link_other"].format(state=link.state, where=where)


def phrasebook(grammar: Any) -> dict[str, list[str]]:
    """Example sentences grouped by intent, shortest first: the help screen's list and "what can you do".

    It walks the grammar's covering examples (a fifth of a second): ``Engine.phrasebook`` keeps the result.
    """
    if grammar is None:
        return {}
    grouped: dict[str, list[str]] = defaultdict(list)
    for sentence, intent in grammar.examples():
        grouped[intent.name].append(sentence)
    return {name: sorted(set(sentences), key=lambda t: (len(t), t))[:EXAMPLES_PER_INTENT]
            for name, sentences in grouped.items()}
