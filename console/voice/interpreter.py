"""Recognizer results and typed lines -> what the console does: the one interpreter every utterance goes through.

The console's engine, ``armconsole listen``, the benchmarks and the tests all hear through this module, so a
rule changed here changes for all of them (two copies of these rules drifted apart once: ``listen`` ignored
the stop words of the user's grammar files).

The rules, in the order they act:

* **Stop words, on every result as it arrives** (partial or final, accepted or rejected): a stop word of the
  grammar anywhere in the text acts at once, before the utterance ends and whatever the rest means.
  Stopping wrongly is the safe error. One stop per utterance: a stop acts unless the same or a stronger
  one already acted, so an emergency stop after a plain stop still escalates. (``act_on_stop``)
* **A final**: a final without words that the recognizer did not reject is no utterance (the endpointer
  closed on a noise): nothing to show or refuse. Otherwise the recognizer's rejection, then the confidence
  floor (``[voice] min_confidence``), then the grammar decide: an ``Intent`` or a ``Rejection`` that says
  why. The final is parsed even when a stop word already acted ("stop listening" still turns listening
  off); only an intent that *is* the stop already acted on is marked ``repeat``, not to be acted on twice.
  (``final``)
* **A spoken amount that has a twin** ("fifteen" / "fifty two"), in a final that became an intent, carries
  a read-back question (``Heard.check``): the engine asks it before the arm moves, because the recognizer
  cannot always hear them apart (console/voice/amount_twins.py). Typed lines are exact and never asked.
* **A typed or scripted line** is a whole utterance at once: an emergency stop word acts alone; a plain stop
  word acts unless the line means stop itself (then the intent does it); the rest is parsed. (``typed``)

The stop-word stage keeps state per utterance and belongs to one result stream (the engine's recognizer
reader thread, or ``listen``); ``final`` and ``typed`` keep none, so the engine's loop may call them.

PURE: the grammar and intents only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, Protocol

from console.voice import intents
from console.voice.amount_twins import twin_question

if TYPE_CHECKING:  # pragma: no cover
    from console.voice.grammar import Grammar

__all__ = ["MAX_LINE_CHARS", "NO_PARSER", "STOP_INTENTS", "Heard", "Interpreter", "Result"]

STOP_INTENTS = ("stop", "emergency_stop")  # weakest first
NO_PARSER = "the command parser is not available"
#: The longest line taken as a command. The longest sentence the grammar can say is about 80 characters;
#: a megabyte pasted into a script would otherwise hold the event loop (and the link's heartbeats) for
#: over a second while the matcher works through it.
MAX_LINE_CHARS = 300

Kind = Literal["partial", "final", "typed"]


class Result(Protocol):
    """What the interpreter reads of a recognizer result (``SpeechResult``, or one that crossed a process)."""

    @property
    def kind(self) -> str: ...
    @property
    def text(self) -> str: ...
    @property
    def confidence(self) -> float: ...
    @property
    def rejected(self) -> str | None: ...


@dataclass(frozen=True)
class Heard:
    """The interpreter's verdict on one result or line. Act on ``stop`` first, then on the verdict.

    ``stop``: the stop intent a stop word calls for *now* ("stop" | "emergency_stop" | None).
    ``intent`` (an ``intents.Intent``) or ``rejection`` (an ``intents.Rejection``, shown to the operator):
    the verdict on a final or a line; both None for a partial, for no utterance, and for a line that
    only e-stops. ``repeat``: ``intent`` is the stop already acted on in this utterance; show it, do not
    act on it again. ``check``: a question to read back before the intent moves the arm (a spoken amount
    with a twin the recognizer may have heard instead: console/voice/amount_twins.py), or None.
    """

    kind: Kind
    text: str
    confidence: float = 1.0
    stop: str | None = None
    intent: intents.Intent | None = None
    rejection: intents.Rejection | None = None
    repeat: bool = False
    check: str | None = None

    @property
    def is_utterance(self) -> bool:
        """False for a partial, an empty line and a wordless final nobody rejected: nothing was said."""
        return self.kind != "partial" and (bool(self.text.strip()) or self.rejection is not None)


class Interpreter:
    """The rules above for one stream of results.

    ``grammar`` None means there is no command grammar (the engine could not load a grammar file): the
    built-in stop words still stop the arm, every command is refused. ``listen`` passes a loaded grammar.
    """

    def __init__(self, grammar: Grammar | None = None, min_confidence: float = 0.0, *,
                 confirm_amount_twins: bool = True) -> None:
        self.grammar = grammar
        self.min_confidence = float(min_confidence)
        self.confirm_amount_twins = confirm_amount_twins
        self._acted: str | None = None  # the stop acted on in the utterance being heard

    # ------------------------------------------------------------------ one stream of results

    def hear(self, result: Result) -> Heard:
        """Both stages for one result, in order: what ``listen`` and the tests use."""
        stop = self.act_on_stop(result)
        if result.kind == "partial":
            return Heard("partial", result.text, float(result.confidence), stop=stop)
        verdict = self.final(result.text, float(result.confidence), result.rejected, self.close_utterance())
        return _with_stop(verdict, stop)

    def act_on_stop(self, result: Result) -> str | None:
        """The stop to act on now for this result, if any; remembered until the utterance closes."""
        word = intents.stop_word(result.text, self.grammar) if result.text else None
        if word is None or not _stronger(word, self._acted):
            return None
        self._acted = word
        return word

    def close_utterance(self) -> str | None:
        """The stop acted on in the utterance that just ended (for its final's verdict); the next starts clean."""
        acted, self._acted = self._acted, None
        return acted

    # ------------------------------------------------------------------ whole utterances (no state)

    def final(self, text: str, confidence: float, rejected: str | None = None,
              acted_stop: str | None = None) -> Heard:
        """The verdict on a final result; ``acted_stop`` is what its utterance's stop words already did."""
        if not text.strip() and rejected is None:
            return Heard("final", text, confidence)  # no utterance
        if rejected is not None:
            return self._refused(text, confidence, f"not recognized as a command ({rejected})")
        if confidence < self.min_confidence:
            return self._refused(text, confidence, f"heard with confidence {confidence:.2f}, below "
                                                   f"[voice] min_confidence {self.min_confidence:.2f}")
        parsed = self._parse(text, confidence)
        if isinstance(parsed, intents.Rejection):
            return Heard("final", text, confidence, rejection=parsed)
        check = twin_question(text, parsed.slots) if self.confirm_amount_twins else None
        return Heard("final", text, confidence, intent=parsed, repeat=_covered(parsed.name, acted_stop), check=check)

    def typed(self, text: str, confidence: float = 1.0) -> Heard:
        """The verdict on a typed or scripted line (stripped); an empty line is no utterance."""
        text = text.strip()
        if not text:
            return Heard("typed", text, confidence)
        if len(text) > MAX_LINE_CHARS:  # not a command: refused before any matching (a stop in it too)
            reason = f"too long to be a command ({len(text)} characters; a command has at most {MAX_LINE_CHARS})"
            return Heard("typed", text[:MAX_LINE_CHARS] + "...", confidence,
                         rejection=intents.Rejection(text[:MAX_LINE_CHARS] + "...", reason))
        word = intents.stop_word(text, self.grammar)
        if word == "emergency_stop":
            return Heard("typed", text, confidence, stop=word)  # acts alone: nothing else on the line matters
        parsed = self._parse(text, confidence)
        if isinstance(parsed, intents.Rejection):
            return Heard("typed", text, confidence, stop=word, rejection=parsed)
        if word is not None and _covered(word, parsed.name):
            word = None  # the line means stop: the intent stops
        return Heard("typed", text, confidence, stop=word, intent=parsed)

    def _parse(self, text: str, confidence: float) -> intents.Intent | intents.Rejection:
        if self.grammar is None:
            return intents.Rejection(text, NO_PARSER)
        return intents.parse(text, self.grammar, confidence)

    def _refused(self, text: str, confidence: float, reason: str) -> Heard:
        return Heard("final", text, confidence, rejection=intents.Rejection(text, reason))


def _stronger(word: str, acted: str | None) -> bool:
    """Act on a stop unless the same or a stronger one already acted in this utterance."""
    return acted is None or STOP_INTENTS.index(word) > STOP_INTENTS.index(acted)


def _covered(name: str, by: str | None) -> bool:
    """Is the stop ``name`` done by the intent ``by`` (the same stop or a stronger one)? False for other intents."""
    return name in STOP_INTENTS and by in STOP_INTENTS and not _stronger(name, by)


def _with_stop(heard: Heard, stop: str | None) -> Heard:
    return heard if stop is None else replace(heard, stop=stop)
