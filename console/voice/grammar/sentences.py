"""The sentences a grammar can say: counted, spelled out, or drawn at random from template trees.

The recognizer grammars, the example corpora and the docs' command counts all
need the set of sentences behind the templates, which is astronomically large
once number ranges and coordinates are in (so it is counted, not listed,
unless asked for). One walk over the tree per purpose lives here, so every
consumer agrees on what the grammar contains.

PURE: standard library, ``numbers`` and the grammar package only.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import random
from collections.abc import Iterator
from typing import TYPE_CHECKING

from console.voice import numbers
from console.voice.grammar.lists import SlotList
from console.voice.grammar.templates import Alt, ListRef, Node, Opt, RuleRef, Seq, Word

if TYPE_CHECKING:
    from console.voice.grammar.model import Grammar


def sentence_count(grammar: Grammar, full: bool = True, fillers: bool = False) -> int:
    """How many sentences the grammar spells out (duplicates across templates counted twice).

    ``full=False`` counts each number range as one value: the number of
    *different commands* rather than of different amounts.
    """
    total = sum(count(grammar, rule.tree, full) for rule in grammar.rules)
    if fillers:
        total *= (len(grammar.prefixes) + 1) * (len(grammar.suffixes) + 1)
    return total


def command_count(grammar: Grammar) -> int:
    """The number of different commands: distinct sentences, each number range counted as one value."""
    one_each = {name: SlotList(name, range=(sl.range[0], sl.range[0])) if sl.range else sl
                for name, sl in grammar.lists.items()}
    single = dataclasses.replace(grammar, lists=one_each)
    return len({" ".join(words) for rule in grammar.rules for words, _ in expand(single, rule.tree, False)})


def count(grammar: Grammar, node: Node, full: bool) -> int:
    """How many sentences ``node`` spells out; ``full=False`` counts a number range as one."""
    if isinstance(node, Word):
        return 1
    if isinstance(node, Seq):
        return functools.reduce(lambda acc, item: acc * count(grammar, item, full), node.items, 1)
    if isinstance(node, Alt):
        return sum(count(grammar, option, full) for option in node.options)
    if isinstance(node, Opt):
        return 1 + count(grammar, node.item, full)
    if isinstance(node, ListRef):
        slot_list = grammar.lists[node.list_name]
        return slot_list.size() if (full or slot_list.values is not None) else 1
    return count(grammar, grammar.expansions[node.name], full)


def count_representative(grammar: Grammar, node: Node) -> int:
    """How many sentences ``expand(..., representative=True)`` yields, without yielding them."""
    if isinstance(node, ListRef):
        return len(grammar.lists[node.list_name].representatives())
    if isinstance(node, Seq):
        return functools.reduce(lambda acc, item: acc * count_representative(grammar, item), node.items, 1)
    if isinstance(node, Alt):
        return sum(count_representative(grammar, option) for option in node.options)
    if isinstance(node, Opt):
        return 1 + count_representative(grammar, node.item)
    if isinstance(node, RuleRef):
        return count_representative(grammar, grammar.expansions[node.name])
    return 1


def expand(grammar: Grammar, node: Node, representative: bool) -> Iterator[tuple[list[str], dict]]:
    """Every (words, slots) the node can produce; ranges by representatives or in full."""
    if isinstance(node, Word):
        yield [node.text], {}
    elif isinstance(node, Seq):
        parts = [list(expand(grammar, item, representative)) for item in node.items]
        for combo in itertools.product(*parts):
            words: list[str] = []
            slots: dict = {}
            for part_words, part_slots in combo:
                words += part_words
                slots.update(part_slots)
            yield words, slots
    elif isinstance(node, Alt):
        for option in node.options:
            yield from expand(grammar, option, representative)
    elif isinstance(node, Opt):
        yield [], {}
        yield from expand(grammar, node.item, representative)
    elif isinstance(node, ListRef):
        slot_list = grammar.lists[node.list_name]
        choices = slot_list.representatives() if representative else slot_list.choices()
        for spoken, value in choices:
            yield spoken.split(), {node.slot: value}
    else:
        yield from expand(grammar, grammar.expansions[node.name], representative)


def expand_all(grammar: Grammar, fillers: bool, full: bool) -> Iterator[tuple[list[str], dict]]:
    """Every sentence of every rule, with every filler prefix and suffix when ``fillers``."""
    befores = [[]] + [p.split() for p in grammar.prefixes] if fillers else [[]]
    afters = [[]] + [s.split() for s in grammar.suffixes] if fillers else [[]]
    for rule in grammar.rules:
        for words, slots in expand(grammar, rule.tree, representative=not full):
            for before in befores:
                for after in afters:
                    yield before + words + after, slots


def random_sentence(grammar: Grammar, node: Node, rng: random.Random) -> tuple[list[str], dict]:
    """One (words, slots) drawn from ``node``: each alternative, option and value by ``rng``."""
    if isinstance(node, Word):
        return [node.text], {}
    if isinstance(node, Seq):
        words: list[str] = []
        slots: dict = {}
        for item in node.items:
            part_words, part_slots = random_sentence(grammar, item, rng)
            words += part_words
            slots.update(part_slots)
        return words, slots
    if isinstance(node, Alt):
        return random_sentence(grammar, rng.choice(node.options), rng)
    if isinstance(node, Opt):
        return random_sentence(grammar, node.item, rng) if rng.random() < 0.5 else ([], {})
    if isinstance(node, ListRef):
        slot_list = grammar.lists[node.list_name]
        if slot_list.values is not None:
            spoken, value = rng.choice(list(slot_list.values.items()))
        else:
            number = rng.randint(*slot_list.range)  # type: ignore[misc]
            spoken, value = numbers.int_to_words(number), slot_list.number_value(number)
        return spoken.split(), {node.slot: value}
    return random_sentence(grammar, grammar.expansions[node.name], rng)
