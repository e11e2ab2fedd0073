"""The generated JSGF recognizes real (synthetic) speech: flite clips decoded by pocketsphinx, then parsed.

This tests the grammar as a recognizer grammar, with no adapter in between:
one clip per command family, decoded against ``Grammar.to_jsgf()`` with the
pocketsphinx settings DESIGN.md found best (``bestpath=False``, a noise floor
under the clip). The recognizer adapters have their own, larger tests.
"""

from __future__ import annotations

import numpy as np
import pocketsphinx
import pytest

from console.voice import intents
from console.voice.grammar import default_grammar
from tests.fixtures.audio import read_clip

SENTENCES = [
    ("turn the base left thirty five degrees", "jog", {"joint": "base", "direction": "left", "degrees": 35}),
    ("move up two centimeters", "move", {"direction": "up", "mm": 20}),
    ("open the gripper", "gripper", {"action": "open"}),
    ("go to pose four", "goto_pose", {"pose": "4"}),
    ("set the speed to fifty percent", "speed", {"percent": 50}),
    ("pick it up", "action", {"name": "pick"}),
    ("emergency stop", "emergency_stop", {}),
    ("move to x one hundred y zero z fifty", "move_to", {"x": 100, "y": 0, "z": 50}),
]


@pytest.fixture(scope="module")
def grammar_decoder():
    pocketsphinx.set_loglevel("ERROR")
    decoder = pocketsphinx.Decoder(lm=None, bestpath=False)
    decoder.add_jsgf_string("commands", default_grammar().to_jsgf())
    decoder.activate_search("commands")
    return decoder


def _decode(decoder, samples: np.ndarray) -> str:
    floor = np.random.default_rng(0).normal(0, 30, samples.size)  # -60 dBFS: files have no room noise
    audio = np.clip(samples + floor, -32768, 32767).astype(np.int16)
    decoder.start_utt()
    decoder.process_raw(audio.tobytes(), full_utt=True)
    decoder.end_utt()
    return decoder.hyp().hypstr if decoder.hyp() else ""


@pytest.mark.parametrize(("sentence", "name", "slots"), SENTENCES)
def test_flite_speech_decodes_through_the_jsgf_to_the_intent(clips, grammar_decoder, sentence, name, slots) -> None:
    heard = _decode(grammar_decoder, read_clip(clips.clip(sentence, "flite:slt")))
    result = intents.parse(heard)
    assert isinstance(result, intents.Intent), (sentence, heard)
    assert (result.name, result.slots) == (name, slots), (sentence, heard)
