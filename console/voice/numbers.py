"""Spoken English numbers <-> ints, both ways.

Parsing turns what a recognizer (or a user typing) produced, "thirty five",
"one hundred and twenty", "minus fifty", "120", into an int. Generating does
the reverse for example sentences and synthetic test audio, in the plain
American form the recognizer grammars are built from ("one hundred twenty",
no "and"), so that ``words_to_int(int_to_words(n)) == n``.

The word tables are public because the grammar builds its recognizer rules
(JSGF, the matcher's regular expression) from the same words: one source.
PURE: standard library only.
"""

from __future__ import annotations

import re

ONES = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")
TEENS = ("ten", "eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen",
         "eighteen", "nineteen")
TENS = ("", "", "twenty", "thirty", "forty", "fifty", "sixty", "seventy", "eighty", "ninety")
NEGATIVE_WORDS = ("minus", "negative")

_SMALL = {word: value for value, word in enumerate(ONES)}
_SMALL.update({word: 10 + value for value, word in enumerate(TEENS)})
_TENS = {word: 10 * value for value, word in enumerate(TENS) if word}
_MULTIPLIERS = {"hundred": 100, "thousand": 1000}

#: Every word a spoken number may contain (besides the digits a user may type).
NUMBER_WORDS = frozenset(_SMALL) | frozenset(_TENS) | frozenset(_MULTIPLIERS) | {"and", "a", *NEGATIVE_WORDS}


def _alternatives(words) -> str:
    return "(?:" + "|".join(sorted((w for w in words if w), key=len, reverse=True)) + ")"


def _number_regex() -> str:
    """A regular expression for one spoken number, every word followed by one space.

    The trailing-space convention lets the grammar concatenate pieces without
    caring which optional parts are present; it also keeps "seven" from
    matching the start of "seventeen".
    """
    ones = _alternatives(ONES[1:])
    below_100 = (f"(?:{_alternatives(TENS)} (?:{ones} )?"
                 f"|{_alternatives(TEENS)} |{ones} )")
    hundreds = f"(?:(?:{ones}|a) hundred (?:(?:and )?{below_100})?)"
    below_1000 = f"(?:{hundreds}|{below_100}|zero )"
    thousands = f"(?:(?:{hundreds}|{below_100}|a )thousand (?:(?:and )?(?:{hundreds}|{below_100}))?)"
    words = f"(?:{thousands}|{below_1000})"
    return f"(?:(?:{_alternatives(NEGATIVE_WORDS)} )?{words}|-?[0-9]+ )"


#: Matches one number (words or digits), each word followed by a space; see ``_number_regex``.
NUMBER_PATTERN = _number_regex()


def words_to_int(text: str) -> int:
    """Parse a spoken or typed number; raise ``ValueError`` when the text is not one number.

    Accepts digits ("120", "-5"), words ("one hundred and twenty", "a hundred",
    "minus thirty five") and hyphens ("thirty-five"). Strict on purpose: "five
    five" or "twenty hundred" are not numbers, so a garbled hypothesis is not
    silently turned into a distance the arm would travel.
    """
    stripped = text.strip()
    if re.fullmatch(r"-?[0-9]+", stripped):
        return int(stripped)
    words = stripped.lower().replace("-", " ").split()
    if not words:
        raise ValueError("no number")
    sign = 1
    if words[0] in NEGATIVE_WORDS:
        sign, words = -1, words[1:]
        if not words:
            raise ValueError(f"{text!r} is not a number")
    if words == ["zero"]:
        return 0
    value = _parse_below_million(words, text)
    return sign * value


def _parse_below_million(words: list[str], text: str) -> int:
    if "thousand" in words:
        at = words.index("thousand")
        high = 1 if words[:at] == ["a"] else _parse_below_thousand(words[:at], text)
        rest = words[at + 1:]
        if rest[:1] == ["and"]:
            rest = rest[1:]
            if not rest:
                raise ValueError(f"{text!r} is not a number")
        low = _parse_below_thousand(rest, text) if rest else 0
        if high == 0:
            raise ValueError(f"{text!r} is not a number")
        return high * 1000 + low
    value = _parse_below_thousand(words, text)
    if value == 0:
        raise ValueError(f"{text!r} is not a number")
    return value


def _parse_below_thousand(words: list[str], text: str) -> int:
    """``[a|one..nine hundred [and]] [below-100]`` -> int (0 for no words)."""
    if not words:
        raise ValueError(f"{text!r} is not a number")
    total = 0
    if "hundred" in words:
        at = words.index("hundred")
        if at != 1 or not (words[0] == "a" or words[0] in ONES[1:]):
            raise ValueError(f"{text!r} is not a number")
        total = 100 * (1 if words[0] == "a" else _SMALL[words[0]])
        words = words[2:]
        if words[:1] == ["and"]:
            words = words[1:]
            if not words:
                raise ValueError(f"{text!r} is not a number")
        if not words:
            return total
    return total + _parse_below_hundred(words, text)


def _parse_below_hundred(words: list[str], text: str) -> int:
    if len(words) == 1 and words[0] in _SMALL and words[0] != "zero":
        return _SMALL[words[0]]
    if len(words) == 1 and words[0] in _TENS:
        return _TENS[words[0]]
    if len(words) == 2 and words[0] in _TENS and words[1] in ONES[1:]:
        return _TENS[words[0]] + _SMALL[words[1]]
    raise ValueError(f"{text!r} is not a number")


def int_to_words(value: int) -> str:
    """The plain spoken form: 35 -> "thirty five", 120 -> "one hundred twenty", -5 -> "minus five"."""
    if value < 0:
        return "minus " + int_to_words(-value)
    if value >= 1_000_000:
        raise ValueError(f"{value} is too large to speak")
    if value == 0:
        return "zero"
    parts: list[str] = []
    thousands, rest = divmod(value, 1000)
    if thousands:
        parts += [_below_thousand(thousands), "thousand"]
    if rest:
        parts.append(_below_thousand(rest))
    return " ".join(parts)


def _below_thousand(value: int) -> str:
    hundreds, rest = divmod(value, 100)
    parts = [ONES[hundreds], "hundred"] if hundreds else []
    if rest:
        parts.append(_below_hundred(rest))
    return " ".join(parts)


def _below_hundred(value: int) -> str:
    if value < 10:
        return ONES[value]
    if value < 20:
        return TEENS[value - 10]
    tens, ones = divmod(value, 10)
    return TENS[tens] + (f" {ONES[ones]}" if ones else "")
