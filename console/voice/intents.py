"""Text -> what the user wants: an ``Intent`` with slots, or a ``Rejection`` that says why not.

This is the one door between words (typed, or a recognizer's final result)
and the planner. It never guesses: text that no sentence template of the
grammar matches is rejected, not forced onto the nearest command, because the
arm must never move on input it did not understand.

``stop_word`` is the exception to waiting for a whole sentence: it looks for
the stop words anywhere in a *partial* result so the engine can halt the arm
while the user is still speaking. A stop heard wrongly is the safe error.

``Intent`` and ``Rejection`` themselves live in the leaf module ``console.intent`` (so the
planner need not import the parser); they are re-exported here, so ``intents.Intent`` still works.

PURE: standard library and the grammar only.
"""

from __future__ import annotations

from console.intent import Intent, Rejection
from console.voice import grammar as grammar_module
from console.voice.grammar import Grammar

__all__ = ["Intent", "Rejection", "parse", "stop_word"]


def parse(text: str, grammar: Grammar | None = None, confidence: float = 1.0) -> Intent | Rejection:
    """Match ``text`` against the grammar (the built-in one when None).

    ``confidence`` is passed through from the recognizer (typed text: 1.0).
    The intent's ``text`` is the normalized sentence that matched.
    """
    grammar = grammar or grammar_module.default_grammar()
    words = grammar.normalize(text)
    if not words:
        return Rejection(text, "nothing to understand: the text is empty")
    result = grammar.match(words)
    if isinstance(result, str):
        return Rejection(text, result)
    name, slots = result
    return Intent(name, slots, confidence, words)


def stop_word(text: str, grammar: Grammar | None = None) -> str | None:
    """"emergency_stop", "stop" or None: does ``text`` (a partial result, say) contain a stop word?

    Matches whole words anywhere in the text, so "please stop now" and
    "stop listening" both stop the arm: better a needless stop than a missed one.
    """
    grammar = grammar or grammar_module.default_grammar()
    return grammar.stop_word(grammar.normalize(text))
