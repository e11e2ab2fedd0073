"""Speech recognizers behind one small interface: audio in, partial and final text out.

Two backends:

- ``pocketsphinx`` (default): the wheel ships a US English model, so it works on a fresh machine with no
  download. Decodes against a JSGF grammar generated from the command grammar, and rejects out-of-grammar
  speech by asking a second decoder (an n-gram LM of the same sentences) for its opinion.
- ``vosk``: used when a vosk model is configured (``--model``, config ``[voice] model``, ``VOSK_MODEL_PATH``).
  Grammar mode with the phrase list; works with any language's model.

A recognizer is blocking and not thread-safe: the engine owns one per audio stream and calls it from a worker
thread. ``accept`` may return several results (partials while speaking, a final when the VAD closes the
utterance); ``flush`` closes an open utterance at the end of input.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from console.errors import UserError

BACKENDS = ("pocketsphinx", "vosk")
DEFAULT_BACKEND = "pocketsphinx"


class ModelUnavailable(UserError):
    """A recognizer or model that cannot be loaded; the message says what to install or configure."""


@dataclass(frozen=True)
class SpeechResult:
    """One recognizer output.

    ``kind`` "partial" (words so far, may change) or "final" (the utterance is over). ``confidence`` 0..1.
    ``audio_time``: stream time (s) at the end of the audio seen when this was produced: latency measurements
    compare it with where the speech really ended. ``rejected`` is the reason a final was NOT accepted as a
    command (out of grammar, disagreement, noise): its ``text`` is then only what the decoder guessed, and
    must never be executed. ``speech_end`` is where the VAD put the end of speech (finals only).
    """

    kind: Literal["partial", "final"]
    text: str
    confidence: float
    audio_time: float
    rejected: str | None = None
    speech_end: float | None = None
    details: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def accepted(self) -> bool:
        return self.kind == "final" and self.rejected is None


class Recognizer(Protocol):
    """Blocking speech recognizer for 16 kHz mono int16 audio."""

    backend: str

    def accept(self, samples: np.ndarray) -> list[SpeechResult]: ...

    def flush(self) -> list[SpeechResult]: ...

    def reset(self) -> None: ...


def phrases_of(grammar: Any) -> list[str]:
    """The phrase list of a Grammar, or a plain sequence of phrases (tests, other languages)."""
    if hasattr(grammar, "vosk_phrases"):
        return list(grammar.vosk_phrases())
    if isinstance(grammar, Sequence) and not isinstance(grammar, str):
        return [str(p) for p in grammar]
    raise TypeError(f"expected a Grammar or a list of phrases, got {type(grammar).__name__}")


def vosk_model_from_env() -> str | None:
    return os.environ.get("VOSK_MODEL_PATH") or None


def create(backend: str, grammar: Any, model_path: str | None = None, *, profile: str | None = None,
           **options: Any) -> Recognizer:
    """Build a recognizer; ``grammar`` is a ``console.voice.grammar.Grammar`` (or a phrase list for vosk).

    ``profile``: a voice profile (``armconsole train``) to adapt pocketsphinx's model with. One that cannot be
    used does not fail: the recognizer runs on the base model and its ``profile_problem`` says why. With vosk
    a profile is a ``UserError`` (profiles adapt pocketsphinx's model only).
    Blocking (loading a vosk model takes seconds): call it from a worker thread in the engine.
    """
    if backend == "pocketsphinx":
        from console.voice.recognizers.pocketsphinx_backend import PocketsphinxRecognizer

        return PocketsphinxRecognizer(grammar, model_path=model_path, profile=profile, **options)
    if profile and backend == "vosk":
        raise UserError(f"voice profile {profile!r} cannot be used with vosk: profiles adapt pocketsphinx's "
                        "acoustic model only; drop --profile (or [voice] profile) or use --backend pocketsphinx")
    if backend == "vosk":
        from console.voice.recognizers.vosk_backend import VoskRecognizer, load_model

        path = model_path or vosk_model_from_env()
        if path is None:
            raise ModelUnavailable(
                "the vosk backend needs a model: run `armconsole models --download` on a machine with "
                "internet, or unpack one from https://alphacephei.com/vosk/models and pass --model DIR "
                "(or set [voice] model in the config, or VOSK_MODEL_PATH); or use --backend pocketsphinx")
        return VoskRecognizer(load_model(path), phrases_of(grammar), **options)
    raise UserError(f"unknown recognizer backend {backend!r}; choose one of {', '.join(BACKENDS)}")
