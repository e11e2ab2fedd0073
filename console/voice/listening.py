"""One audio stream through one recognizer to intents: the voice pipeline used by `listen` and the engine.

The recognizer is blocking, so each block is decoded in a worker thread (``asyncio.to_thread``) while the
loop stays free for the UI and the serial link. Results become ``VoiceEvent``s:

- ``partial``: words so far (live transcript); when they contain a stop word, a ``stop`` /
  ``emergency_stop`` **intent** follows at once, flagged ``from_partial``, without waiting for the end of the
  utterance. Stop wins: it is emitted even when the final is later rejected.
- ``final``: the recognizer's last word on an utterance, then exactly one ``intent`` or ``rejected``.
  A final is only executed when the recognizer accepted it AND its text parses as a command.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from console.voice.audio import AudioSource
from console.voice.recognizers import Recognizer, SpeechResult

EventType = Literal["partial", "final", "intent", "rejected"]


@dataclass(frozen=True)
class VoiceEvent:
    type: EventType
    text: str
    audio_time: float
    confidence: float = 0.0
    name: str | None = None
    slots: dict[str, Any] = field(default_factory=dict)
    reason: str | None = None
    from_partial: bool = False
    speech_end: float | None = None
    intent: Any = None  # the intents.Intent, for the engine

    def to_json(self) -> dict[str, Any]:
        data: dict[str, Any] = {"type": self.type, "text": self.text,
                                "confidence": round(self.confidence, 3), "audio_time": round(self.audio_time, 3)}
        if self.type == "intent":
            data.update(name=self.name, slots=self.slots, from_partial=self.from_partial)
        if self.type == "rejected":
            data["reason"] = self.reason
        if self.speech_end is not None:
            data["speech_end"] = round(self.speech_end, 3)
        return data


class Interpreter:
    """Turns recognizer results into events; remembers whether this utterance already stopped the arm."""

    def __init__(self, grammar: Any = None, min_confidence: float = 0.0) -> None:
        from console.voice import intents

        self._intents = intents
        self.grammar = grammar
        self.min_confidence = min_confidence
        self._stop_sent: str | None = None

    def events(self, results: Iterable[SpeechResult]) -> list[VoiceEvent]:
        out: list[VoiceEvent] = []
        for result in results:
            out.extend(self._partial(result) if result.kind == "partial" else self._final(result))
        return out

    def _partial(self, result: SpeechResult) -> list[VoiceEvent]:
        events = [VoiceEvent("partial", result.text, result.audio_time, result.confidence)]
        word = self._intents.stop_word(result.text)
        if word is not None and self._stop_sent is None:
            self._stop_sent = word
            events.append(VoiceEvent("intent", result.text, result.audio_time, 1.0, name=word,
                                     from_partial=True))
        return events

    def _final(self, result: SpeechResult) -> list[VoiceEvent]:
        stop_sent, self._stop_sent = self._stop_sent, None
        events = [VoiceEvent("final", result.text, result.audio_time, result.confidence,
                             speech_end=result.speech_end)]
        reason = result.rejected
        if reason is None and result.confidence < self.min_confidence:
            reason = f"confidence {result.confidence:.2f} below [voice] min_confidence {self.min_confidence:.2f}"
        if reason is not None:
            events.append(VoiceEvent("rejected", result.text, result.audio_time, result.confidence,
                                     reason=reason, speech_end=result.speech_end))
            return events
        parsed = self._intents.parse(result.text, self.grammar)
        if isinstance(parsed, self._intents.Rejection):
            events.append(VoiceEvent("rejected", result.text, result.audio_time, result.confidence,
                                     reason=parsed.reason, speech_end=result.speech_end))
        elif parsed.name == stop_sent:
            pass  # already acted on from the partial
        else:
            confidence = min(float(parsed.confidence), result.confidence)
            events.append(VoiceEvent("intent", result.text, result.audio_time, confidence, name=parsed.name,
                                     slots=dict(parsed.slots), speech_end=result.speech_end, intent=parsed))
        return events


async def listen(source: AudioSource, recognizer: Recognizer, grammar: Any = None,
                 min_confidence: float = 0.0) -> AsyncIterator[VoiceEvent]:
    """Decode ``source`` until it ends, yielding events; the recognizer runs in a worker thread."""
    import asyncio

    interpreter = Interpreter(grammar, min_confidence)
    try:
        async for block in source:
            results = await asyncio.to_thread(recognizer.accept, block.samples)
            for event in interpreter.events(results):
                yield event
        results = await asyncio.to_thread(recognizer.flush)
        for event in interpreter.events(results):
            yield event
    finally:
        source.close()


def decode_samples(recognizer: Recognizer, samples, block: int = 480, grammar: Any = None) -> list[VoiceEvent]:
    """Synchronous whole-signal decoding in blocks (benchmarks and tests: no event loop needed)."""
    interpreter = Interpreter(grammar)
    events: list[VoiceEvent] = []
    for start in range(0, len(samples), block):
        events.extend(interpreter.events(recognizer.accept(samples[start:start + block])))
    events.extend(interpreter.events(recognizer.flush()))
    return events
