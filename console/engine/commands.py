"""The control intents: the commands that act at once, never behind a motion, in one table.

Why a table: stop, e-stop, resume, yes/cancel, listening, speed and status control the motion itself, so
they must not wait in the queue behind it ("stop" queued behind the move it should stop is useless).
Every other intent is a motion (or a recording command) and waits its turn in the engine's queue. Adding
a control intent is one function and one row in ``CONTROL``.

Each handler is ``handler(engine, intent, source, text) -> bool`` (True: it acted). They use the engine's
public methods only, the same interface the TUI and scripts have.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from console.engine import conversation
from console.arm.planner import apply_speed
from console.voice.intents import Intent, Rejection

if TYPE_CHECKING:
    from console.engine.core import Engine

__all__ = ["CANCEL_WORDS", "CONFIRM_WORDS", "CONTROL", "IMMEDIATE_INTENTS", "act_now"]

ControlHandler = Callable[["Engine", Intent, str, str], bool]

CONFIRM_WORDS = frozenset({"confirm", "yes"})
CANCEL_WORDS = frozenset({"cancel", "no"})


def _emergency_stop(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    engine.emergency_stop(source)
    return True


def _stop(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    engine.halt(source)
    return True


def _resume(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    return engine.resume(source)


def _answer(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    """Yes or cancel to the pending question; "cancel" with no question during a motion is a stop."""
    no = intent.name in CANCEL_WORDS
    if no and not engine.awaiting_answer and engine.state.moving:
        engine.halt(source)  # "cancel that" during a motion: the everyday stop
        return True
    if not engine.awaiting_answer:
        engine.reject(text, "there is nothing waiting for a yes or cancel", source)
        return False
    (engine.cancel if no else engine.confirm)()
    return True


def _listen(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    engine.spawn(engine.set_listening(str(intent.slots["state"])))
    return True


def _speed(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    """A spoken speed change: the planner's ladder (faster/slower) and bounds, then set_speed."""
    result = apply_speed(engine.limits, intent)
    if isinstance(result, Rejection):
        engine.reject(text, result.reason, source)
        return False
    limits, reply = result
    engine.say(reply)
    return engine.set_speed(int(round(limits.speed_scale * 100)), source)


def _status(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    engine.emit("status", **engine.state.to_json())
    engine.reply(conversation.position_text(engine.state.tip), "position")
    return True


def _question(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    """A question: answered in words from the state; nothing moves and nothing is written to the link."""
    reply = conversation.answer(str(intent.slots["topic"]), engine, source)
    details = {"commands": reply.details} if reply.details else {}
    engine.reply(reply.text, reply.topic, **details)
    return True


CONTROL: dict[str, ControlHandler] = {
    "emergency_stop": _emergency_stop,
    "stop": _stop,
    "resume": _resume,
    "confirm": _answer,
    "yes": _answer,
    "cancel": _answer,
    "no": _answer,
    "listen": _listen,
    "speed": _speed,
    "status": _status,
    "question": _question,
}

#: Intents that act at once, never waiting behind a motion (they control the motion itself).
IMMEDIATE_INTENTS = frozenset(CONTROL)


def act_now(engine: Engine, intent: Intent, source: str, text: str) -> bool:
    """Run a control intent; anything else is refused (it would have to wait its turn)."""
    handler = CONTROL.get(intent.name)
    if handler is None:
        engine.reject(text, f"{intent.name!r} cannot act immediately", source)
        return False
    return handler(engine, intent, source, text)
