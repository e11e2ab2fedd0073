"""Audio lost mid-sentence is refused, not acted on (console/voice/recognizers/audio_gaps.py).

The hazard: the capture falls behind inside a sentence and what is left of it is another command
(a hole after "move the elbow up" leaves a 5-degree jog nobody asked for). Here the hole is real
(samples cut out of a real clip, as an overflowing device loses them) and the recognizer is the real
pocketsphinx one; only the feeder's ``mark_gap()`` stands in for the device's overflow report, which no
test can provoke on demand. The engine's own path (a blocked loop drops microphone blocks) is tested in
tests/test_engine_microphone.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from console.voice.audio import read_wav
from console.voice.listening import Listener
from console.voice.recognizers.audio_gaps import GAP_REASON, GapGuard
from tests.voice_decoding import grammar, recognizer  # noqa: F401 - the module's fixtures

pytestmark = pytest.mark.slow

BLOCK = 480  # 30 ms
SENTENCE = "move the elbow up ten degrees"


def feed(recognizer, grammar, samples: np.ndarray, gap_at: int | None = None, lost: int = 0) -> list:  # noqa: F811
    """Blocks of ``samples`` through a GapGuard and the interpreter; at sample ``gap_at``, ``lost`` samples
    go missing and the guard is told. Returns the VoiceEvents."""
    recognizer.reset()
    guard, listener = GapGuard(recognizer), Listener(grammar)
    events = []
    start = 0
    while start < len(samples):
        if gap_at is not None and start >= gap_at:
            start, gap_at = start + lost, None
            guard.mark_gap()
            continue
        events += listener.events(guard.accept(samples[start:start + BLOCK]))
        start += BLOCK
    return events + listener.events(guard.flush())


def silence(seconds: float) -> np.ndarray:
    return np.zeros(int(seconds * 16000), dtype=np.int16)


def verdicts(events) -> list[tuple]:
    return [(e.type, e.name, e.slots) if e.type == "intent" else (e.type, e.reason)
            for e in events if e.type in ("intent", "rejected")]


@pytest.fixture(scope="module")
def sentence(clips) -> np.ndarray:
    return np.concatenate([silence(1.0), read_wav(clips.clip(SENTENCE)), silence(1.0)])


def onset(samples: np.ndarray) -> int:
    """Where the speech starts (the clip has a silent lead of its own)."""
    return int(np.nonzero(np.abs(samples.astype(np.int32)) > 300)[0][0])


def test_the_whole_sentence_is_understood(recognizer, grammar, sentence):  # noqa: F811
    assert verdicts(feed(recognizer, grammar, sentence)) == [
        ("intent", "jog", {"joint": "elbow", "direction": "up", "degrees": 10})]


def test_a_hole_in_the_sentence_refuses_it_even_when_what_is_left_parses(recognizer, grammar,  # noqa: F811
                                                                        sentence):
    # 0.4 s cut out of the speech, as a device that overflowed loses it. What is left still parses here
    # (checked first); what a hole leaves cannot be trusted to mean what was said, so it is refused.
    hole, lost = onset(sentence) + int(0.9 * 16000), int(0.4 * 16000)  # into "ten degrees" (1.5 s of speech)
    cut = np.concatenate([sentence[:hole], sentence[hole + lost:]])
    assert [e.type for e in feed(recognizer, grammar, cut) if e.type in ("intent", "rejected")] == ["intent"]
    events = feed(recognizer, grammar, sentence, gap_at=hole, lost=lost)
    assert verdicts(events) == [("rejected", f"not recognized as a command ({GAP_REASON})")]


def test_a_gap_long_before_the_speech_refuses_nothing(recognizer, grammar, sentence):  # noqa: F811
    samples = np.concatenate([silence(1.0), sentence])
    events = feed(recognizer, grammar, samples, gap_at=onset(samples) - int(1.2 * 16000), lost=BLOCK)
    assert verdicts(events) == [("intent", "jog", {"joint": "elbow", "direction": "up", "degrees": 10})]


def test_a_gap_just_before_the_speech_may_have_cut_its_first_word(recognizer, grammar, sentence):  # noqa: F811
    events = feed(recognizer, grammar, sentence, gap_at=onset(sentence) - 3 * BLOCK, lost=BLOCK)
    assert verdicts(events) == [("rejected", f"not recognized as a command ({GAP_REASON})")]


def test_a_stop_in_a_damaged_utterance_still_stops(recognizer, grammar, clips):  # noqa: F811
    samples = np.concatenate([silence(1.0), read_wav(clips.clip("stop")), silence(1.0)])
    events = feed(recognizer, grammar, samples, gap_at=onset(samples) - 3 * BLOCK, lost=BLOCK)
    assert ("intent", "stop", {}) in verdicts(events)
    assert not any(e.type == "intent" and e.name != "stop" for e in events)
