"""Listening through the real microphone code path: PulseAudio null sink -> sounddevice InputStream ->
the engine's recognizer thread -> intents -> the simulated arm. No sound card is needed, and nothing is
mocked: PortAudio calls back from its own thread exactly as with a real microphone.
"""

from __future__ import annotations

import asyncio

import pytest

from tests.helpers import wait_until, wait_until_async

pytestmark = pytest.mark.timeout(120)


async def wait_player(player) -> None:
    """Until the clip has been played into the sink."""
    await wait_until_async(lambda: player.poll() is not None, 60, "paplay finished the clip", interval=0.05)


async def test_a_command_spoken_into_the_microphone_moves_the_arm(pulse_microphone, make_engine, clips) -> None:
    clip = clips.clip("open the gripper")
    engine, rec = await make_engine(listen="on")
    assert engine.state.listening == "on", engine.state.voice_reason
    levels_before = len(rec.of("level"))
    # Like a user, say it again when it was not understood: on a loaded machine PulseAudio's playback can
    # glitch and the recognizer (rightly) refuses garbled speech. Its accuracy is tested in test_voice_*.
    intent = None
    for _attempt in range(3):
        since = len(rec.events)
        await wait_player(pulse_microphone.play(clip))
        # A final is parsed in the same call that publishes it: its intent or its refusal follows at once.
        heard = await rec.wait_for(lambda e: e.type in ("intent", "rejected"), timeout=20, since=since)
        intent = heard if heard.type == "intent" else None
        if intent is not None:
            break
    assert intent is not None, f"never understood; last heard {heard.data}"
    assert intent.data["name"] == "gripper" and intent.data["source"] == "voice"
    await engine.wait_idle()
    assert engine.state.joints[5] == pytest.approx(engine.model.gripper_open_deg)
    assert len(rec.of("level")) > levels_before  # the level meter was fed from the device
    assert any(e.data["kind"] == "partial" for e in rec.of("transcript"))


async def test_push_to_talk_feeds_the_recognizer_only_while_talking(pulse_microphone, make_engine, clips) -> None:
    clip = clips.clip("close the gripper")
    engine, rec = await make_engine(listen="push_to_talk")
    assert engine.state.listening == "push_to_talk", engine.state.voice_reason
    await wait_player(pulse_microphone.play(clip))
    # Nothing marks what the recognizer did not hear: give it longer than it takes to answer a clip, then
    # check that it heard nothing (the positive half below waits for its event).
    await asyncio.sleep(1.0)
    assert rec.of("transcript") == [] and rec.of("intent") == []
    assert rec.of("level"), "the microphone is open (level meter) even while not talking"

    engine.push_to_talk(True)
    await wait_player(pulse_microphone.play(clip))
    # Whether the recognizer then accepts the command is its business (tests/test_voice_*); here the
    # point is that the audio reached it only while talking.
    heard = await rec.wait_for(lambda e: e.type == "transcript" and e.data["kind"] == "final", timeout=20)
    assert "gripper" in heard.data["text"]
    engine.push_to_talk(False)


async def test_listening_off_closes_the_microphone(pulse_microphone, make_engine, clips) -> None:
    engine, rec = await make_engine(listen="on")
    assert await engine.set_listening("off")
    await asyncio.sleep(0.2)  # level events already on their way from the closed stream land before clear()
    rec.clear()
    await wait_player(pulse_microphone.play(clips.clip("open the gripper")))
    await asyncio.sleep(1.0)  # a stretch in which nothing may arrive: no event marks a microphone that is off
    assert rec.of("level") == [] and rec.of("transcript") == []


async def test_audio_lost_while_speaking_is_refused_not_acted_on(pulse_microphone, make_engine, clips) -> None:
    """The loop frozen mid-sentence until the device has delivered more blocks than the microphone's queue
    holds (a computer too busy to keep up): the oldest blocks are dropped, the recognizer is told of the hole
    (audio_gaps), and the sentence is refused with the reason."""
    from console.voice.audio import MicrophoneSource
    from console.voice.recognizers.audio_gaps import GAP_REASON

    clip = clips.clip("move the elbow up ten degrees")
    engine, rec = await make_engine(listen="on")
    assert engine.state.listening == "on", engine.state.voice_reason
    joints = list(engine.state.joints)
    player = pulse_microphone.play(clip)
    await rec.wait_for(lambda e: e.type == "transcript" and e.data["kind"] == "partial", timeout=20)
    mic = engine.voice.microphone
    overflowing = mic.callbacks + MicrophoneSource.QUEUE_BLOCKS + 10
    # the loop's own thread waits (the loop is frozen), for PortAudio's callbacks in theirs
    wait_until(lambda: mic.callbacks >= overflowing, 20, "the device delivered more than the queue holds")
    heard = await rec.wait_for(lambda e: e.type in ("intent", "rejected"), timeout=20)
    await wait_player(player)
    assert heard.type == "rejected" and GAP_REASON in heard.data["reason"], heard.data
    assert rec.of("intent") == [] and list(engine.state.joints) == joints
