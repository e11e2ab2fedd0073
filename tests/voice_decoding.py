"""The pocketsphinx recognizer on the built-in grammar, shared by the recognizer and stop-word tests.

Imported by a test module (``from tests.voice_decoding import decode, grammar, recognizer``), the two
fixtures are that module's own: one grammar and one recognizer per module, as each module had before.
"""

from __future__ import annotations

import pytest

from console.voice import grammar as grammar_module
from console.voice import recognizers
from console.voice.audio import read_wav
from console.voice.listening import decode_samples


@pytest.fixture(scope="module")
def grammar():
    return grammar_module.load_grammar()


@pytest.fixture(scope="module")
def recognizer(grammar):
    return recognizers.create("pocketsphinx", grammar)


def decode(recognizer, grammar, path):
    """A whole WAV through the recognizer from a clean start, as VoiceEvents (the interpreter's verdicts)."""
    recognizer.reset()
    return decode_samples(recognizer, read_wav(path), grammar=grammar)
