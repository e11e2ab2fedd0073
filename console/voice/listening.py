"""One audio stream through one recognizer to intents, in-process: ``armconsole listen``, benchmarks, tests.

What results mean is decided by the interpreter (``console.voice.interpreter``), the same one the console's
engine uses; this module decodes and reports. The recognizer is blocking, so each block is decoded in a
worker thread of the listener's own (``decoder_thread``) while the loop stays free. Each result becomes ``VoiceEvent``s, in
this order:

1. the result itself: ``partial`` (words so far, the live transcript) or ``final`` (the recognizer's last
   word on an utterance);
2. when its text holds a stop word of the grammar (the user's files included) and no stop as strong acted
   in this utterance yet, a ``stop`` / ``emergency_stop`` **intent** at once, ``from_partial`` when a
   partial carried it: stop wins, even when the final is later rejected;
3. after a final, one ``intent`` or ``rejected``; none for a wordless final the recognizer did not reject
   (no utterance), nor for an intent that is the stop already reported.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

from console import priority
from console.voice import grammar as grammar_module
from console.voice.audio import AudioSource
from console.voice.interpreter import Heard, Interpreter
from console.voice.recognizers import Recognizer, SpeechResult
from console.voice.recognizers.audio_gaps import GapGuard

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
    check: str | None = None  # the read-back question before it moves the arm (Heard.check)

    def to_json(self) -> dict[str, Any]:
        data: dict[str, Any] = {"type": self.type, "text": self.text,
                                "confidence": round(self.confidence, 3), "audio_time": round(self.audio_time, 3)}
        if self.type == "intent":
            data.update(name=self.name, slots=self.slots, from_partial=self.from_partial)
            if self.check is not None:
                data["check"] = self.check
        if self.type == "rejected":
            data["reason"] = self.reason
        if self.speech_end is not None:
            data["speech_end"] = round(self.speech_end, 3)
        return data


class Listener:
    """One result stream heard through the interpreter, as ``VoiceEvent``s. ``grammar`` None: the built-in one."""

    def __init__(self, grammar: Any = None, min_confidence: float = 0.0) -> None:
        self.interpreter = Interpreter(grammar if grammar is not None else grammar_module.default_grammar(),
                                       min_confidence)

    def events(self, results: Iterable[SpeechResult]) -> list[VoiceEvent]:
        return [event for result in results for event in _events(result, self.interpreter.hear(result))]


def _events(result: SpeechResult, heard: Heard) -> list[VoiceEvent]:
    end = result.speech_end
    events = [VoiceEvent(result.kind, result.text, result.audio_time, result.confidence, speech_end=end)]
    if heard.stop is not None:
        events.append(VoiceEvent("intent", result.text, result.audio_time, 1.0, name=heard.stop,
                                 from_partial=result.kind == "partial"))
    if heard.rejection is not None:
        events.append(VoiceEvent("rejected", result.text, result.audio_time, result.confidence,
                                 reason=heard.rejection.reason, speech_end=end))
    elif heard.intent is not None and not heard.repeat:
        intent = heard.intent
        events.append(VoiceEvent("intent", result.text, result.audio_time, float(intent.confidence),
                                 name=intent.name, slots=dict(intent.slots), speech_end=end, intent=intent,
                                 check=heard.check))
    return events


async def listen(source: AudioSource, recognizer: Recognizer, grammar: Any = None,
                 min_confidence: float = 0.0) -> AsyncIterator[VoiceEvent]:
    """Decode ``source`` until it ends, yielding events; the recognizer runs in a worker thread."""
    import asyncio

    listener = Listener(grammar, min_confidence)
    guarded = GapGuard(recognizer)  # an utterance that lost audio is refused (audio_gaps)
    decoder, loop = decoder_thread(), asyncio.get_running_loop()
    try:
        async for block in source:
            if block.gap:
                guarded.mark_gap()
            results = await loop.run_in_executor(decoder, guarded.accept, block.samples)
            for event in listener.events(results):
                yield event
        results = await loop.run_in_executor(decoder, guarded.flush)
        for event in listener.events(results):
            yield event
    finally:
        decoder.shutdown(wait=False)
        source.close()


def decoder_thread() -> ThreadPoolExecutor:
    """The one worker thread a listener decodes in, at the decoder's priority (console/priority.py): a
    decoder that the machine's other work slows below real time drops audio, and the utterance is refused.
    Its own thread, so that no shared worker of the process keeps the raised priority afterwards."""
    return ThreadPoolExecutor(1, thread_name_prefix="decoder", initializer=priority.raise_thread_priority,
                              initargs=(priority.DECODER_NICE,))


def decode_samples(recognizer: Recognizer, samples, block: int = 480, grammar: Any = None) -> list[VoiceEvent]:
    """Synchronous whole-signal decoding in blocks (benchmarks and tests: no event loop needed)."""
    listener = Listener(grammar)
    events: list[VoiceEvent] = []
    for start in range(0, len(samples), block):
        events.extend(listener.events(recognizer.accept(samples[start:start + block])))
    events.extend(listener.events(recognizer.flush()))
    return events
