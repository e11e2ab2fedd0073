"""Spoken amounts that a recognizer cannot tell from their twin: "fifteen" and "fifty (two)".

Why this exists: "-teen" and "-ty" differ only in the last syllable's vowel length and a final nasal, and the
built-in acoustic model does not hear the difference in every voice. Measured (docs/voice.md, "Amounts that
sound alike"): for espeak-ng's en-us voice, forced alignment scores "sixteen degrees" better as "sixty" or
"sixty two", "seventy" better as "seventeen" (by a wider margin than many correct readings win by), and both
word decoders hear "fifteen" as "fifty two", so no agreement or score margin can catch it. The arm moved 52
degrees for "fifteen" (acceptance F1).

So a spoken command whose amount has a twin is read back before the arm moves ("did you say fifty two
degrees, not fifteen?"): a yes from the operator is the only evidence that can tell them apart. Typed and
scripted lines are exact and are never asked. ``[voice] confirm_amount_twins = false`` turns it off for a
speaker whose profile hears them apart.

PURE: words only.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["AMOUNT_SLOTS", "TEENS", "TENS", "twin_question", "twins"]

AMOUNT_SLOTS = frozenset({"degrees", "mm", "percent", "x", "y", "z"})
"""Slots that say how far or how fast the arm moves."""

#: thirteen..nineteen and their -ty twins; "twenty" has no "-teen" twin ("twelve" sounds nothing like it).
TEENS = ("thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen")
TENS = ("thirty", "forty", "fifty", "sixty", "seventy", "eighty", "ninety")
_UNITS = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine")


def twins(text: str) -> list[tuple[str, str]]:
    """Every number in ``text`` that has a twin, as (what was heard, what it may have been).

    "fifteen" -> ("fifteen", "fifty"); "fifty" -> ("fifty", "fifteen"); "fifty two" -> ("fifty two",
    "fifteen"): the recognizer heard the -teen's last syllable as "-ty two" (F1).
    """
    words = text.lower().split()
    found: list[tuple[str, str]] = []
    for i, word in enumerate(words):
        if word in TEENS:
            found.append((word, TENS[TEENS.index(word)]))
        elif word in TENS:
            teen = TEENS[TENS.index(word)]
            unit = words[i + 1] if i + 1 < len(words) and words[i + 1] in _UNITS else None
            found.append((f"{word} {unit}" if unit else word, teen))
    return found


def twin_question(text: str, slots: Iterable[str]) -> str | None:
    """The read-back question for a spoken command, or None when its amounts cannot be confused.

    ``slots``: the command's slot names; only a command with an amount (``AMOUNT_SLOTS``) is asked ("go to
    pose fifteen" names a pose, not a distance).
    """
    if not AMOUNT_SLOTS & set(slots):
        return None
    found = twins(text)
    if not found:
        return None
    said = " and ".join(f"{heard}, not {other}" for heard, other in found)
    return f"did you say {said}? say yes to go ahead, or cancel"
