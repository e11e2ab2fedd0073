"""Slot lists: the values a ``{list}`` in a template stands for.

A list either maps spoken forms to values (``values = {waist = "base"}``) or
is a number range spoken in words (``range = [1, 180]``, optional ``scale``
to convert units, e.g. centimetres -> millimetres, and ``text = true`` for
slots whose value is the digits as a string, e.g. pose "2").

The matcher accepts any spoken number where a range list stands and then asks
the list, so "turn the base left five hundred degrees" is rejected with a
reason ("out of range") instead of "no command matches"; the recognizer
grammars and the samplers ask the same list for the numbers inside the range.

PURE: standard library and ``numbers`` only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from console.voice import numbers


@dataclass
class SlotList:
    """The values a slot can take: spoken forms -> values, or a spoken number range."""

    name: str
    values: dict[str, str | int] | None = None
    range: tuple[int, int] | None = None
    scale: int = 1
    text: bool = False
    unit: str = ""

    def value_of(self, spoken: str) -> tuple[Any, str | None]:
        """(slot value, None) or (None, why the spoken value is refused)."""
        if self.values is not None:
            return self.values[spoken], None
        number = numbers.words_to_int(spoken)
        low, high = self.range  # type: ignore[misc]
        if not low <= number <= high:
            unit = f" {self.unit}" if self.unit else ""
            return None, f"amount {number}{unit} is out of range ({low} to {high}{unit})"
        return self.number_value(number), None

    def number_value(self, number: int) -> int | str:
        """What a spoken number puts in the slot: scaled, or its digits for a ``text`` list."""
        return str(number) if self.text else number * self.scale

    def choices(self) -> list[tuple[str, Any]]:
        """Every (spoken form, value) pair; number ranges spelled out."""
        if self.values is not None:
            return list(self.values.items())
        low, high = self.range  # type: ignore[misc]
        return [(numbers.int_to_words(n), self.number_value(n)) for n in range(low, high + 1)]

    def representatives(self) -> list[tuple[str, Any]]:
        """A few choices standing for the whole list: both ends and the middle of a range."""
        if self.values is not None:
            return list(self.values.items())
        low, high = self.range  # type: ignore[misc]
        picks = sorted({low, high, (low + high) // 2})
        return [(numbers.int_to_words(n), self.number_value(n)) for n in picks]

    def size(self) -> int:
        """How many values (so sentence counts need not spell a range out)."""
        if self.values is not None:
            return len(self.values)
        return self.range[1] - self.range[0] + 1  # type: ignore[index]
