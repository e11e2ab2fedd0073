"""Speech through the engine: real WAV clips (espeak-ng / flite) -> the real pocketsphinx recognizer ->
intents -> the real simulated arm. The stop word must act on a *partial* result, before the utterance ends.
"""

from __future__ import annotations

import asyncio

import pytest

from tests.fixtures.engine import last_write_at, state_shows_the_board
from tests.helpers import require_tool
from tests.link_helpers import frames_pass

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def espeak_clip(clips):
    require_tool("espeak-ng")
    return lambda text: clips.clip(text, voice="espeak:en-us")


@pytest.mark.timing  # the stop's latency, and at most two frames after it
async def test_emergency_stop_from_a_partial_result_interrupts_a_move(make_engine, espeak_clip, clips) -> None:
    clip = espeak_clip("emergency stop")
    engine, rec = await make_engine()
    await engine.play_wav(clips.silence(0.3), realtime=False)  # the recognizer is loaded before the move
    assert engine.set_speed(20)
    motion = engine.jog("base", 80.0)  # a long move: about 3.5 s at 20 % speed
    await rec.wait_for(lambda e: e.type == "frame")
    played = asyncio.create_task(engine.play_wav(clip, realtime=True))

    estop = await rec.wait_for(lambda e: e.type == "estop", timeout=20)
    assert estop.data["source"] == "voice" and "emergency" in estop.data["text"]
    assert 0 <= estop.data["latency_ms"] < 1000  # recognizer thread -> executor.stop() + link.stop()
    assert await motion is False
    await played
    # It acted on a partial: the stop came before the utterance's final result.
    finals = [e for e in rec.of("transcript") if e.data["kind"] == "final"]
    assert finals and finals[0].t > estop.t
    partials_before = [e for e in rec.of("transcript") if e.data["kind"] == "partial" and e.t <= estop.t + 0.001]
    assert partials_before or rec.events.index(estop) < rec.events.index(finals[0])
    assert last_write_at(engine) <= estop.t  # not one setpoint written after the e-stop
    assert engine.state.estopped
    base_deg = engine.state.joints[0]
    assert 0.0 < base_deg < 80.0  # stopped on the way
    # The firmware holds where it was stopped, and the state shows it.
    first = await state_shows_the_board(engine)
    later = await frames_pass(engine.link, 10, since=first)  # 200 ms of the board's clock
    assert later.pulses == first.pulses


async def test_a_spoken_command_flows_to_transcript_and_intent(make_engine, clips) -> None:
    engine, rec = await make_engine()
    assert await engine.play_wav(clips.clip("open the gripper"), realtime=False)
    final = next(e for e in rec.of("transcript") if e.data["kind"] == "final")
    assert "open the gripper" in final.data["text"]
    intent = rec.last("intent")
    assert intent is not None and intent.data["name"] == "gripper"
    assert intent.data["slots"] == {"action": "open"} and intent.data["source"] == "voice"
    assert engine.state.last_final["text"] == final.data["text"]
    assert engine.state.voice_available


async def test_speech_that_is_not_a_command_never_moves_the_arm(make_engine, clips) -> None:
    engine, rec = await make_engine()
    before = list(engine.state.joints)
    await engine.play_wav(clips.clip("the weather is lovely in the mountains today"), realtime=False)
    assert rec.of("frame") == []
    assert engine.state.joints == tuple(before)
    finals = [e for e in rec.of("transcript") if e.data["kind"] == "final"]
    # Either nothing was finalized, or what was heard was refused with a reason: never an executed intent.
    if finals:
        assert rec.of("rejected"), "a final that is not a command must be refused with a reason"


async def test_a_recognizer_that_dies_is_reported_and_restarted_on_the_next_use(make_engine, clips) -> None:
    import os
    import signal

    engine, rec = await make_engine()
    assert await engine.play_wav(clips.silence(0.2), realtime=False)
    pid = engine.voice.recognizer_pid
    os.kill(pid, signal.SIGKILL)
    await rec.wait_for(lambda e: e.type == "error" and "recognizer stopped" in e.data["message"])
    assert not engine.state.voice_available
    assert await engine.play_wav(clips.clip("open the gripper"), realtime=False)
    assert engine.voice.recognizer_pid != pid
    assert engine.state.voice_available
    assert any(e.data["kind"] == "final" for e in rec.of("transcript"))


async def test_a_voice_profile_that_cannot_be_used_is_reported_and_voice_goes_on(make_engine, clips, tmp_path,
                                                                                monkeypatch) -> None:
    """Issue 12: a missing (or damaged, or foreign) profile stops nothing: the engine says which profile and
    why in one error event, and the base model hears the next command."""
    from tests.fixtures.engine import engine_config

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))  # the child process inherits it
    config = engine_config(tmp_path)
    config.voice.profile = "nobody"
    engine, rec = await make_engine(config)
    assert await engine.play_wav(clips.clip("open the gripper"), realtime=False)
    errors = [e for e in rec.of("error") if "voice profile" in str(e.data)]
    assert len(errors) == 1 and "nobody" in str(errors[0].data) and "base model" in str(errors[0].data)
    final = next(e for e in rec.of("transcript") if e.data["kind"] == "final")
    assert "open the gripper" in final.data["text"]
