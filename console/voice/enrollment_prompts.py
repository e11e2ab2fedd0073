"""The sentences a speaker reads to enroll: drawn from the command grammar so that the recordings hold the
sounds the console will have to hear.

Adaptation learns how *this* speaker says the phones of the command words, so the prompts must contain those
words: every **command word** (the words the arm's joints, directions, grips, poses, sequences and steps are
named with, and the stop words), every **number word** and every **unit**. A greedy set cover over a fixed, seeded pool of grammar sentences picks, each round, the sentence that
says the most of what is still missing (ties: the shorter, then the alphabetically first), so the result is
the same on every machine; once everything is said, the next sentences cover it all a second time. The chosen
prompts are then ordered short sentences first (a newcomer warms up on "wave" before reading coordinates) and
numbered ``p01``, ``p02``, ...: the ids name the recordings (``DIR/p01.wav``).

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import random
from collections import Counter
from dataclasses import dataclass
from typing import Any

from console.voice import numbers
from console.voice.grammar.sentences import random_sentence

DEFAULT_COUNT = 31  # the issue asks 30; this wave's new commands need one more to say every command word
POOL_PER_RULE = 60
"""Random sentences drawn per template for the pool (with the covering examples): enough that numbers of all
shapes and long coordinate sentences are in it, few enough that choosing takes a fraction of a second."""

MAX_SWAP_PASSES = 40

UNIT_WORDS = frozenset({"degree", "degrees", "millimeter", "millimeters", "centimeter", "centimeters",
                        "percent", "times"})


@dataclass(frozen=True)
class Prompt:
    """One sentence to read: ``id`` names its recording (``<id>.wav``)."""

    id: str
    text: str

    def to_json(self) -> dict[str, str]:
        return {"id": self.id, "text": self.text}


def number_words(grammar: Any) -> set[str]:
    """The words the grammar's numbers are spoken with (the ones its ranges can reach)."""
    words = set(numbers.ONES[1:]) | set(numbers.TEENS) | {w for w in numbers.TENS if w} | {"hundred"}
    ranges = [sl.range for sl in grammar.lists.values() if sl.range]
    if any(low <= 0 <= high for low, high in ranges):
        words.add("zero")
    if any(low < 0 for low, _ in ranges):
        words |= set(numbers.NEGATIVE_WORDS)
    return words & grammar.vocabulary()


def command_words(grammar: Any) -> set[str]:
    """The words that name what the arm does: closed slot-list values and the stop words."""
    words: set[str] = set()
    for slot_list in grammar.lists.values():
        for spoken in (slot_list.values or {}):
            words |= set(spoken.split())
    for phrases in grammar.stop_words.values():
        for phrase in phrases:
            words |= set(phrase.split())
    return (words & grammar.vocabulary()) - number_words(grammar) - UNIT_WORDS


def targets(grammar: Any) -> dict[str, set[str]]:
    """What the default prompts must say at least once, by kind."""
    return {
        "command": command_words(grammar),
        "number": number_words(grammar),
        "unit": UNIT_WORDS & grammar.vocabulary(),
    }


def missing(grammar: Any, prompts: list[Prompt]) -> dict[str, set[str]]:
    """The targets that ``prompts`` do not say, by kind (empty sets: full coverage)."""
    said = set().union(*(_said(grammar, p.text) for p in prompts)) if prompts else set()
    return {kind: wanted - said for kind, wanted in targets(grammar).items()}


def choose_prompts(grammar: Any, count: int = DEFAULT_COUNT) -> list[Prompt]:
    """``count`` prompts covering the targets (see the module docstring), short first, ids p01..."""
    wanted = set().union(*targets(grammar).values())
    pool = _pool(grammar)
    covers = {text: _said(grammar, text) for text in pool}
    chosen: list[str] = []
    left = set(wanted)
    lengths = {text: len(text.split()) for text in pool}
    while len(chosen) < count and len(chosen) < len(pool):
        if not left:
            left = set(wanted)  # everything said once: cover it again
        best = min((text for text in pool if text not in chosen),
                   key=lambda text: (-len(covers[text] & left), lengths[text], text))
        if not covers[best] & left:
            left = set()  # nothing in the pool says what is left: start the next round
            continue
        chosen.append(best)
        left -= covers[best]
    if len(chosen) <= len(pool):
        chosen = _improve(chosen, pool, covers, wanted)
    chosen.sort(key=lambda text: (len(text.split()), text))
    width = max(2, len(str(len(chosen))))
    return [Prompt(f"p{index:0{width}d}", text) for index, text in enumerate(chosen, 1)]


def _improve(chosen: list[str], pool: list[str], covers: dict[str, set[str]], wanted: set[str]) -> list[str]:
    """Swap chosen sentences for pool sentences while that says more of ``wanted`` (greedy cover leaves a few
    targets out when the default count is tight)."""
    chosen = list(chosen)
    for _ in range(MAX_SWAP_PASSES):
        said = Counter(word for text in chosen for word in covers[text] & wanted)
        lacking = wanted - set(said)
        if not lacking:
            break
        swapped = False
        for index, old in enumerate(chosen):
            unique = {word for word in covers[old] & wanted if said[word] == 1}
            taken = set(chosen)
            best = min((text for text in pool if text not in taken and unique <= covers[text]
                        and covers[text] & lacking),
                       key=lambda text: (-len(covers[text] & lacking), len(text.split()), text), default=None)
            if best is not None:
                chosen[index] = best
                swapped = True
                break
        if not swapped:
            break
    return chosen


class _ZeroFriendly(random.Random):
    """A seeded generator that draws 0 from a range holding it one time in ten: "zero" is one value among
    hundreds in a coordinate range, and would otherwise hardly ever be in the pool."""

    def randint(self, a: int, b: int) -> int:
        if a <= 0 <= b and self.random() < 0.1:
            return 0
        return super().randint(a, b)


def _pool(grammar: Any) -> list[str]:
    """The candidate sentences: the grammar's covering examples plus a seeded random sample per template."""
    pool = {sentence for sentence, _ in grammar.examples()}
    rng = _ZeroFriendly(12)
    for rule in grammar.rules:
        for _ in range(POOL_PER_RULE):
            words, _ = random_sentence(grammar, rule.tree, rng)
            pool.add(" ".join(words))
    # Numbers are drawn spelled the one way (``minus``); the grammar also hears the other negative words.
    for word in numbers.NEGATIVE_WORDS[1:]:
        pool |= {text.replace("minus", word) for text in pool if " minus " in text}
    return sorted(pool)


def _said(grammar: Any, text: str) -> set[str]:
    """The words of ``text``, as coverage targets."""
    return set(text.split())
