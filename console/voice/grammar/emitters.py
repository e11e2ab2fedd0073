"""The recognizer grammars: JSGF for pocketsphinx, a phrase list for vosk, and the vocabulary.

A recognizer constrained to the command sentences hears commands far better
than one with a general language model (DESIGN.md, section 6), and building
its grammar from the same templates as the matcher means every sentence it
can return is one the matcher accepts. Number ranges hold exactly the numbers
inside the range, built from shared sub-rules so a range of a thousand values
does not become a thousand alternatives.

PURE: standard library, ``numbers`` and the grammar package only.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from console.voice import numbers
from console.voice.grammar.lists import SlotList
from console.voice.grammar.sentences import expand_all, sentence_count
from console.voice.grammar.templates import Alt, ListRef, Node, Opt, Seq, Word, walk

if TYPE_CHECKING:
    from console.voice.grammar.model import Grammar


def to_jsgf(grammar: Grammar) -> str:
    """A JSGF grammar whose public ``<command>`` rule covers every sentence (pocketsphinx)."""
    rules: dict[str, str] = {}
    command_refs = []
    for index, rule in enumerate(grammar.rules):
        name = f"{rule.intent}_{index}"
        rules[name] = _jsgf(rule.tree)
        command_refs.append(f"<{name}>")
    for name, tree in grammar.expansions.items():
        rules[f"x_{name}"] = _jsgf(tree)
    for name in _used_lists(grammar):
        rules[f"list_{name}"] = _jsgf_list(grammar.lists[name])
    if any(grammar.lists[name].range for name in _used_lists(grammar)):  # shared pieces of number rules
        rules["digit"] = " | ".join(numbers.ONES[1:])
        rules["n1_99"] = " | ".join(_jsgf_below_100(1, 99))
    body = "(" + " | ".join(command_refs) + ")"
    if grammar.prefixes:
        rules["filler_prefix"] = " | ".join(grammar.prefixes)
        body = f"[<filler_prefix>] {body}"
    if grammar.suffixes:
        rules["filler_suffix"] = " | ".join(grammar.suffixes)
        body = f"{body} [<filler_suffix>]"
    lines = ["#JSGF V1.0;", "", "grammar armconsole;", "", f"public <command> = {body};", ""]
    lines += [f"<{name}> = {expansion};" for name, expansion in rules.items()]
    return "\n".join(lines) + "\n"


def vocabulary(grammar: Grammar) -> set[str]:
    """Every word a recognizer may have to produce (its dictionary must know them all)."""
    jsgf = to_jsgf(grammar)
    body = jsgf.split("grammar armconsole;", 1)[1]
    body = re.sub(r"<[^<>]*>|public|[=;|()\[\]]", " ", body)
    return set(body.split())


def vosk_phrases(grammar: Grammar, max_sentences: int = 5000) -> list[str]:
    """The vosk grammar: every sentence when there are few enough, else the words plus ``[unk]``.

    With ranges and coordinates the sentence count is astronomical, so the
    default grammar yields the word list; the matcher then decides whether
    what vosk heard is a command.
    """
    if sentence_count(grammar, full=True, fillers=True) <= max_sentences:
        sentences = {" ".join(words) for words, _ in expand_all(grammar, fillers=True, full=True)}
        return sorted(sentences)
    return sorted(vocabulary(grammar)) + ["[unk]"]


def _jsgf(node: Node) -> str:
    if isinstance(node, Word):
        return node.text
    if isinstance(node, Seq):
        return " ".join(_jsgf(item) for item in node.items)
    if isinstance(node, Alt):
        return "(" + " | ".join(_jsgf(option) for option in node.options) + ")"
    if isinstance(node, Opt):
        return "[" + _jsgf(node.item) + "]"
    if isinstance(node, ListRef):
        return f"<list_{node.list_name}>"
    return f"<x_{node.name}>"


def _used_lists(grammar: Grammar) -> list[str]:
    trees = [rule.tree for rule in grammar.rules] + list(grammar.expansions.values())
    used = {n.list_name for tree in trees for n in walk(tree) if isinstance(n, ListRef)}
    return sorted(used)


# --------------------------------------------------------------------------- JSGF numbers

def _jsgf_list(slot_list: SlotList) -> str:
    if slot_list.values is not None:
        return " | ".join(sorted(slot_list.values))
    low, high = slot_list.range  # type: ignore[misc]
    options = []
    if low < 0:
        negatives = _jsgf_non_negative(max(1, -high), -low)
        options.append(f"({' | '.join(numbers.NEGATIVE_WORDS)}) ({' | '.join(negatives)})")
    if high >= 0:
        options += _jsgf_non_negative(max(low, 0), high)
    return " | ".join(options)


def _jsgf_non_negative(low: int, high: int) -> list[str]:
    """JSGF alternatives for every number in [low, high] (0 <= low <= high <= 999), compactly.

    Whole decades and hundreds become shared sub-rules (``<digit>``,
    ``<n1_99>``) instead of hundreds of spelled-out alternatives.
    """
    options = []
    if low == 0:
        options.append("zero")
        low = 1
    if low <= min(high, 99):
        options += _jsgf_below_100(low, min(high, 99))
    for hundred in range(1, 10):
        tail_low, tail_high = max(low - 100 * hundred, 0), min(high - 100 * hundred, 99)
        if tail_low > tail_high:
            continue
        head = f"{numbers.ONES[hundred]} hundred"
        if tail_low == 0 and tail_high == 99:
            options.append(f"{head} [[and] <n1_99>]")
            continue
        if tail_low == 0:
            options.append(head)
            tail_low = 1
        if tail_low <= tail_high:
            options.append(f"{head} [and] ({' | '.join(_jsgf_below_100(tail_low, tail_high))})")
    return options


def _jsgf_below_100(low: int, high: int) -> list[str]:
    """JSGF alternatives for [low, high] within 1..99."""
    options = [numbers.int_to_words(n) for n in range(low, min(high, 19) + 1)]
    for tens in range(2, 10):
        start = 10 * tens
        if start + 9 < low or start > high:
            continue
        word = numbers.TENS[tens]
        if low <= start and start + 9 <= high:
            options.append(f"{word} [<digit>]")
            continue
        options += [numbers.int_to_words(n) for n in range(max(start, low), min(start + 9, high) + 1)]
    return options

