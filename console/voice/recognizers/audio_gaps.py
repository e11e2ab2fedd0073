"""Audio lost while someone speaks: that utterance is refused, never acted on.

Why: on a loaded computer the capture can fall behind. PortAudio then reports an input overflow, or one of
the console's bounded queues drops its oldest block (fresh audio is worth more than old). The recognizer
hears a sentence with a hole in it, and a hole can leave a complete, different command: "move the elbow up
[ten degrees]" decodes as "move the elbow up", which jogs by the default step (seen in a load run). The arm
must never move on input it did not hear, so the final of an utterance that lost audio is rejected with
the reason, and the operator says it again. Stop words in it still act: the interpreter acts on a stop
before it judges the final, and a stop is always safe.

``GapGuard`` sits between whoever feeds audio (``armconsole listen``, the engine's recognizer process) and
the recognizer: the feeder calls ``mark_gap()`` where audio went missing, and every final of an utterance
that was being spoken then, or that began within ``LEAD_S`` after it (the lost audio may have held its
first word), comes out rejected.

PURE: bookkeeping over the recognizer protocol, no audio I/O.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from console.voice.recognizers import Recognizer, SpeechResult
from console.voice.recognizers.endpointing import RATE

__all__ = ["GAP_REASON", "LEAD_S", "GapGuard"]

GAP_REASON = "audio was lost while you spoke (the computer fell behind); say it again"
#: A gap this long before the speech was detected may have swallowed its first word (the endpointer's
#: pre-roll is its 0.2 s window and two frames, its onset detection needs a few frames more).
LEAD_S = 0.6


class GapGuard:
    """Feeds ``recognizer`` and refuses the finals of utterances that lost audio (module docstring)."""

    def __init__(self, recognizer: Recognizer) -> None:
        self.recognizer = recognizer
        self._time = 0.0  # stream seconds accepted
        self._heard_words = False  # a partial with words since the last final (recognizers without in_speech)
        self._damaged = False  # the utterance being heard lost audio
        self._gap_at: float | None = None  # a gap in silence, which may cut the start of the next utterance
        self._was_speaking = False

    def mark_gap(self) -> None:
        """Audio is missing right before the samples that come next."""
        if self._speaking():
            self._damaged = True
        else:
            self._gap_at = self._time

    def accept(self, samples: Any) -> list[SpeechResult]:
        self._time += len(samples) / RATE
        return self._guard(self.recognizer.accept(samples))

    def flush(self) -> list[SpeechResult]:
        return self._guard(self.recognizer.flush())

    def reset(self) -> None:
        self.recognizer.reset()
        self._damaged, self._gap_at, self._heard_words, self._was_speaking = False, None, False, False

    def _speaking(self) -> bool:
        in_speech = getattr(self.recognizer, "in_speech", None)
        return bool(in_speech) if in_speech is not None else self._heard_words

    def _guard(self, results: list[SpeechResult]) -> list[SpeechResult]:
        out = []
        for result in results:
            self._watch_onset()
            if result.kind == "partial":
                self._heard_words = self._heard_words or bool(result.text)
                out.append(result)
                continue
            if self._damaged and (result.text or result.rejected is not None):
                # The hole's reason wins over the recognizer's: what to do about it (say it again) is clearer.
                result = replace(result, rejected=GAP_REASON)
            out.append(result)
            self._damaged, self._heard_words = False, False
        self._watch_onset()
        return out

    def _watch_onset(self) -> None:
        """An utterance that starts within ``LEAD_S`` of a gap in silence inherits it."""
        speaking = self._speaking()
        if speaking and not self._was_speaking and self._gap_at is not None:
            self._damaged = self._damaged or self._time - self._gap_at <= LEAD_S
            self._gap_at = None
        elif self._gap_at is not None and self._time - self._gap_at > LEAD_S:
            self._gap_at = None
        self._was_speaking = speaking
