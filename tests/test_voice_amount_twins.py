"""Spoken amounts with a twin ("fifteen" / "fifty two") are read back before the arm moves (acceptance F1).

The rule's words are pure (console/voice/amount_twins.py); the interpreter attaches the question to a spoken
final only; the engine asks it before the motion, on the simulated arm, through the final's real entry point
(``Engine.on_final``, which the recognizer's reader calls).
"""

from __future__ import annotations

import pytest

from console.voice import amount_twins
from console.voice.grammar import load_grammar
from console.voice.interpreter import Interpreter


@pytest.mark.parametrize("text,found", [
    ("raise the shoulder fifteen degrees", [("fifteen", "fifty")]),
    ("raise the shoulder fifty two degrees", [("fifty two", "fifteen")]),
    ("turn left thirty degrees", [("thirty", "thirteen")]),
    ("move to x one hundred fifty y forty z nineteen", [("fifty", "fifteen"), ("forty", "fourteen"),
                                                        ("nineteen", "ninety")]),
    ("turn left twenty five degrees", []),
    ("move up two centimeters", []),
])
def test_numbers_with_a_twin(text, found):
    assert amount_twins.twins(text) == found


def test_only_amounts_are_asked_about():
    assert amount_twins.twin_question("go to pose fifteen", {"pose"}) is None
    question = amount_twins.twin_question("raise the shoulder fifty two degrees", {"joint", "direction", "degrees"})
    assert question == "did you say fifty two, not fifteen? say yes to go ahead, or cancel"


def test_the_interpreter_reads_back_spoken_finals_only():
    interpreter = Interpreter(load_grammar())
    spoken = interpreter.final("raise the shoulder fifty two degrees", 0.9)
    assert spoken.intent is not None and spoken.intent.slots["degrees"] == 52
    assert spoken.check is not None and "not fifteen" in spoken.check
    assert interpreter.final("raise the shoulder twenty degrees", 0.9).check is None
    assert interpreter.typed("raise the shoulder fifty two degrees").check is None  # typed lines are exact
    quiet = Interpreter(load_grammar(), confirm_amount_twins=False)
    assert quiet.final("raise the shoulder fifty two degrees", 0.9).check is None


async def test_a_heard_amount_with_a_twin_moves_only_after_yes(make_engine) -> None:
    engine, rec = await make_engine()
    start = list(engine.state.joints)
    engine.on_final("turn the base left fifty two degrees", 0.92, None)
    asked = await rec.wait_for(lambda e: e.type == "confirm")
    assert "did you say fifty two, not fifteen" in asked.data["reason"]
    assert rec.of("frame") == [], "nothing moves before the answer"
    engine.cancel()
    refused = await rec.wait_for(lambda e: e.type == "rejected")
    assert refused.data["reason"] == "not confirmed"
    await engine.wait_idle()
    assert list(engine.state.joints) == start

    since = len(rec.events)
    engine.on_final("turn the base left fifty two degrees", 0.92, None)
    await rec.wait_for(lambda e: e.type == "confirm", since=since)
    assert await engine.submit_text("yes", source="voice")
    await rec.wait_for(lambda e: e.type == "progress" and e.data["fraction"] >= 1.0, since=since)
    await engine.wait_idle()
    assert engine.state.joints[0] == pytest.approx(start[0] + 52.0)


async def test_a_typed_amount_is_not_read_back(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.submit_text("turn the base left fifty two degrees")
    assert rec.of("confirm") == []
