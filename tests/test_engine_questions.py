"""Questions answered in words (issue 13, section 2): from a known state, with the expected content, and
without a setpoint written while answering.

The engine runs on the simulated arm (the firmware's C core on a pty). Spoken finals are handed to the
engine's own final callback (``on_final``), the recognizer's hand-over point: the words are what the tests
about recognition cover; here the question is what the console says back.
"""

from __future__ import annotations

import numpy as np
import pytest

from console.engine import conversation
from tests.fixtures.engine import Recorder

pytestmark = pytest.mark.timeout(120)


async def ask(engine, rec: Recorder, text: str, source: str = "keyboard") -> dict:
    """Ask, and return the reply event's data; no setpoint may go out meanwhile."""
    since = len(rec.events)
    wire = list(engine.link.wire_pulses or [])
    if source == "voice":
        engine.on_final(text, 0.9, None)
    else:
        assert await engine.submit_text(text, source)
    reply = await rec.wait_for(lambda e: e.type == "reply", since=since)
    assert not [e for e in rec.events[since:] if e.type == "frame"], f"{text!r} moved the arm"
    assert list(engine.link.wire_pulses or []) == wire
    assert engine.state.last_reply == {"text": reply.data["text"], "topic": reply.data["topic"]}
    return reply.data


async def test_each_question_gets_the_answer_the_state_gives(make_engine) -> None:
    engine, rec = await make_engine()
    assert await engine.execute("go home")
    tip = engine.state.tip

    where = await ask(engine, rec, "where is the gripper")
    assert where["topic"] == "position"
    assert f"x {tip.x / 10:.0f}, y {tip.y / 10:.0f}, z {tip.z / 10:.0f} centimeters" in where["text"]

    assert (await ask(engine, rec, "what are you holding"))["text"] == conversation.REPLIES["holding_no"]
    assert await engine.execute("grab it")
    assert (await ask(engine, rec, "are you holding something"))["text"] == conversation.REPLIES["holding_yes"]

    assert engine.set_speed(40)
    assert (await ask(engine, rec, "how fast are you"))["text"] == "My speed is 40 percent."

    link = (await ask(engine, rec, "is the link up"))["text"]
    assert link.startswith("The link is up") and link.endswith("the simulated arm.")  # or "up but degraded": a loaded CPU

    can = await ask(engine, rec, "what can you do")
    assert can["text"] == conversation.REPLIES["abilities"]
    commands = can["commands"]
    assert {"jog", "gripper", "goto_pose", "stop", "question"} <= set(commands)
    assert all(1 <= len(examples) <= conversation.EXAMPLES_PER_INTENT for examples in commands.values())


async def test_which_pose_is_the_nearest_saved_one_within_the_tolerance(make_engine) -> None:
    engine, rec = await make_engine()
    assert (await ask(engine, rec, "what pose is this"))["text"] == conversation.REPLIES["pose_empty"]
    here = np.array(engine.state.joints)
    engine.save_pose("two")
    assert (await ask(engine, rec, "which pose are you in"))["text"] == "This is pose two."
    assert await engine.execute("turn left twenty degrees")
    away = (await ask(engine, rec, "what pose is this"))["text"]
    assert away == "This is not a saved pose. The nearest is two, 20 degrees away."
    assert np.allclose(engine.state.joints[1:], here[1:], atol=0.5)


async def test_what_did_you_hear_tells_the_last_utterance_and_what_became_of_it(make_engine) -> None:
    engine, rec = await make_engine()
    assert (await ask(engine, rec, "what did you hear"))["text"] == conversation.REPLIES["heard_none"]
    engine.on_final("make me a sandwich", 0.8, None)
    heard = await ask(engine, rec, "what did you hear", source="voice")  # about the final before the question
    assert heard["text"].startswith("I heard \u201cmake me a sandwich\u201d and did not act on it: no command")
    engine.on_final("open the gripper", 0.9, None)
    await rec.wait_for(lambda e: e.type == "plan")
    await engine.wait_idle()
    typed = await ask(engine, rec, "what did you hear")  # typed: about the latest final
    assert typed["text"] == "I heard \u201copen the gripper\u201d and understood it as gripper."


async def test_status_replies_the_same_way(make_engine) -> None:
    engine, rec = await make_engine()
    reply = await ask(engine, rec, "status")
    assert reply["topic"] == "position" and reply["text"] == conversation.position_text(engine.state.tip)
    assert rec.last("status") is not None
