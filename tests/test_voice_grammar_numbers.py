"""Spoken numbers both ways: the parser the matcher uses and the generator that writes example sentences."""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.voice import numbers


@pytest.mark.parametrize(("text", "value"), [
    ("zero", 0), ("one", 1), ("nine", 9), ("ten", 10), ("thirteen", 13), ("nineteen", 19),
    ("twenty", 20), ("thirty five", 35), ("thirty-five", 35), ("ninety nine", 99),
    ("one hundred", 100), ("a hundred", 100), ("one hundred twenty", 120), ("one hundred and twenty", 120),
    ("three hundred five", 305), ("nine hundred ninety nine", 999), ("one thousand", 1000),
    ("two thousand and five", 2005), ("minus fifty", -50), ("negative seven", -7),
    ("120", 120), ("-4", -4), ("  Forty Two ", 42),
])
def test_words_to_int_reads_spoken_and_typed_numbers(text: str, value: int) -> None:
    assert numbers.words_to_int(text) == value


@pytest.mark.parametrize("text", [
    "", "and", "hundred", "five five", "twenty hundred", "one hundred and", "zero zero", "minus",
    "twenty ten", "ten five", "a", "one hundred one hundred", "fifty percent", "thousand",
])
def test_words_to_int_refuses_what_is_not_one_number(text: str) -> None:
    with pytest.raises(ValueError):
        numbers.words_to_int(text)


@pytest.mark.parametrize(("value", "words"), [
    (0, "zero"), (7, "seven"), (15, "fifteen"), (40, "forty"), (35, "thirty five"),
    (100, "one hundred"), (120, "one hundred twenty"), (305, "three hundred five"),
    (1000, "one thousand"), (-50, "minus fifty"),
])
def test_int_to_words_speaks_the_plain_american_form(value: int, words: str) -> None:
    assert numbers.int_to_words(value) == words


@given(st.integers(min_value=0, max_value=999))
def test_round_trip_0_to_999(value: int) -> None:
    assert numbers.words_to_int(numbers.int_to_words(value)) == value


@given(st.integers(min_value=-999_999, max_value=999_999))
def test_round_trip_and_regex_cover_every_spoken_number(value: int) -> None:
    words = numbers.int_to_words(value)
    assert numbers.words_to_int(words) == value
    # The matcher finds numbers with NUMBER_PATTERN (every word followed by a space).
    assert re.fullmatch(numbers.NUMBER_PATTERN, words + " ")


def test_number_pattern_does_not_split_words() -> None:
    assert re.fullmatch(numbers.NUMBER_PATTERN, "seventeen ")
    assert not re.fullmatch(numbers.NUMBER_PATTERN, "seven teen ")
    assert not re.fullmatch(numbers.NUMBER_PATTERN, "sevent ")


@given(st.lists(st.sampled_from(sorted(numbers.NUMBER_WORDS)), min_size=1, max_size=7))
def test_whatever_the_pattern_matches_parses(words: list[str]) -> None:
    """The matcher finds numbers with the pattern and then parses them: the two must agree."""
    text = " ".join(words)
    if re.fullmatch(numbers.NUMBER_PATTERN, text + " "):
        numbers.words_to_int(text)
    else:
        with pytest.raises(ValueError):
            numbers.words_to_int(text)


def test_a_thousand() -> None:
    assert numbers.words_to_int("a thousand") == 1000
    assert numbers.words_to_int("a thousand and one") == 1001
    with pytest.raises(ValueError):
        numbers.words_to_int("zero thousand")
