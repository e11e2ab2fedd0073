"""Spoken replies with the real espeak-ng, written to WAV files (no sound card needed)."""

from __future__ import annotations

import threading
import time
import wave
from pathlib import Path

import numpy as np
import pytest

from console.voice.speech_out import Speaker, short
from tests.helpers import require_tool, wait_until

pytestmark = pytest.mark.timeout(60)


def wav_stats(path: Path) -> tuple[float, float]:
    """(duration s, RMS of the samples) of a 16-bit WAV."""
    with wave.open(str(path)) as w:
        frames = w.readframes(w.getnframes())
        rate = w.getframerate()
    samples = np.frombuffer(frames, dtype=np.int16).astype(float)
    return len(samples) / rate, float(np.sqrt(np.mean(samples**2))) if len(samples) else 0.0


def test_a_reply_is_synthesized_by_espeak_ng(tmp_path):
    require_tool("espeak-ng")
    out = tmp_path / "reply.wav"
    changes: list[bool] = []
    speaker = Speaker(enabled="on", command=["espeak-ng", "-w", str(out), "{text}"], tail_s=0.1,
                      on_change=changes.append)
    try:
        assert speaker.enabled, speaker.reason
        assert speaker.say("moving to pose one")
        assert speaker.is_speaking  # listening pauses from the moment the reply is queued
        assert speaker.wait_quiet(20)
        duration, rms = wav_stats(out)
        assert 0.5 < duration < 5.0 and rms > 100.0  # real speech, not silence
        assert speaker.spoken == ["moving to pose one"] and speaker.failures == 0
        assert changes == [True, False]
    finally:
        speaker.close()


def test_say_returns_before_the_synthesizer_is_done(tmp_path):
    require_tool("espeak-ng")
    out = tmp_path / "slow.wav"
    # A slow synthesizer: half a second before espeak-ng even starts.
    command = ["sh", "-c", 'sleep 0.5; espeak-ng -w "$0" "$1"', str(out), "{text}"]
    speaker = Speaker(enabled="on", command=command, tail_s=0.0)
    try:
        assert speaker.say("I can't reach that")
        assert not out.exists() and speaker.is_speaking  # say() did not wait for it
        assert speaker.wait_quiet(20)
        assert out.exists() and wav_stats(out)[1] > 100.0
    finally:
        speaker.close()


def test_a_newer_reply_replaces_the_waiting_one(tmp_path):
    log = tmp_path / "log.txt"
    command = ["sh", "-c", 'sleep 0.3; echo "$1" >> "$0"', str(log), "{text}"]
    speaker = Speaker(enabled="on", command=command, tail_s=0.0)
    try:
        speaker.say("one")
        wait_until(lambda: speaker.spoken, 5, '"one" is playing', interval=0.005)
        speaker.say("two")
        speaker.say("three")  # replaces "two", which never played
        assert speaker.wait_quiet(10)
        assert log.read_text().split() == ["one", "three"]
        assert speaker.dropped == 1
    finally:
        speaker.close()


@pytest.mark.timing  # inside the 0.3 s tail, in wall-clock time
def test_tail_keeps_listening_paused_a_little_after_the_reply(tmp_path):
    speaker = Speaker(enabled="on", command=["true"], tail_s=0.3)
    try:
        speaker.say("done")
        wait_until(lambda: speaker.spoken, 5, "the reply was handed to the synthesizer", interval=0.005)
        time.sleep(0.1)  # `true` has long finished (no event says so); the tail is still running
        assert speaker.is_speaking
        assert speaker.wait_quiet(5)
    finally:
        speaker.close()


def test_auto_is_off_over_ssh_and_on_forces_it():
    assert not Speaker(enabled="auto", command=["true"], environ={"SSH_CONNECTION": "1 2 3 4"}).enabled
    auto_ssh = Speaker(enabled="auto", command=["true"], environ={"SSH_TTY": "/dev/pts/1"})
    assert not auto_ssh.enabled and "SSH" in auto_ssh.reason
    assert not auto_ssh.say("hello")
    assert Speaker(enabled="on", command=["true"], environ={"SSH_TTY": "/dev/pts/1"}).enabled
    assert Speaker(enabled="auto", command=["true"], environ={}).enabled
    off = Speaker(enabled="off", command=["true"])
    assert not off.enabled and not off.say("x")


def test_a_missing_command_turns_speech_off_with_a_reason():
    speaker = Speaker(enabled="on", command="no-such-synthesizer --fast")
    assert not speaker.enabled and "no-such-synthesizer" in speaker.reason and "not found" in speaker.reason


def test_config_section_and_whole_config_are_accepted():
    from console.config import Config

    config = Config()
    config.speech.enabled = "on"
    config.speech.command = "true --voice x"
    speaker = Speaker(config)
    assert speaker.enabled and speaker.command == ["true", "--voice", "x"]
    assert Speaker(config.speech).command == ["true", "--voice", "x"]


def test_on_change_may_call_back_into_the_speaker():
    calls: list[bool] = []
    holder: dict[str, Speaker] = {}

    def on_change(value: bool) -> None:
        calls.append(value)
        holder["s"].is_speaking  # touching the speaker from its own callback must not deadlock

    speaker = Speaker(enabled="on", command=["true"], tail_s=0.0, on_change=on_change)
    holder["s"] = speaker
    try:
        speaker.say("a")
        assert speaker.wait_quiet(5)
        assert calls == [True, False]
    finally:
        speaker.close()
    assert not any(t.name == "speaker" and t.is_alive() for t in threading.enumerate())


def test_replies_are_short_single_lines():
    assert short("  moving\n to   pose two ") == "moving to pose two"
    long = "I can't do that: " + "very " * 40 + "far"
    cut = short(long)
    assert len(cut) <= 123 and cut.endswith("...") and "\n" not in cut
