"""Words -> intent: each template compiled to one anchored regex, tried in order.

Text that no template matches is rejected, never pushed onto the nearest
command: the arm must not move on input it did not understand. Templates are
tried in order and the first match wins (the user's files come before the
built-in one; tests check that no built-in sentence has two readings). A
template whose words fit but whose amount is outside its range gives that as
the reason, which says more than "no command matches".

A regex per template rather than a parser of our own: the templates are
regular, Python's engine backtracks over optional words and alternatives for
us.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from console.voice import numbers
from console.voice.grammar.slots import ordered_slots
from console.voice.grammar.templates import Alt, Node, Opt, RuleRef, Seq, Word

if TYPE_CHECKING:
    from console.voice.grammar.model import Grammar, Rule


def match(grammar: Grammar, words: str) -> tuple[str, dict[str, Any]] | str:
    """Normalized words -> (intent name, slots) of the first rule that fits, or why none does."""
    out_of_range: str | None = None
    for rule in grammar.rules:
        result = match_rule(grammar, rule, words)
        if isinstance(result, dict):
            return rule.intent, result
        out_of_range = out_of_range or result
    return out_of_range or f"no command matches {words!r}"


def interpretations(grammar: Grammar, words: str) -> list[tuple[str, dict[str, Any], Rule]]:
    """Every rule that accepts ``words``, with its reading: more than one distinct reading is an ambiguity."""
    readings = []
    for rule in grammar.rules:
        result = match_rule(grammar, rule, words)
        if isinstance(result, dict):
            readings.append((rule.intent, result, rule))
    return readings


def match_rule(grammar: Grammar, rule: Rule, words: str) -> dict[str, Any] | str | None:
    """The slots if ``rule`` accepts ``words``; a reason if it fits but an amount is out of range."""
    found = rule.regex.fullmatch(words + " ")  # type: ignore[union-attr]
    if found is None:
        return None
    slots = dict(rule.defaults)
    for group, (list_name, slot) in rule.groups.items():
        spoken = found.group(group)
        if spoken is None:
            continue
        try:
            value, problem = grammar.lists[list_name].value_of(spoken.strip())
        except ValueError:  # numbers.NUMBER_PATTERN and words_to_int agree (tested); never guess if not
            return None
        if problem:
            return problem
        slots[slot] = value
    return ordered_slots(slots)


def stop_word(grammar: Grammar, words: str) -> str | None:
    """The stop intent named by any stop word in ``words``; emergency wins over plain stop."""
    padded = f" {words} "
    for intent in ("emergency_stop", "stop"):
        if any(f" {phrase} " in padded for phrase in grammar.stop_words.get(intent, [])):
            return intent
    return None


def compile_rule(grammar: Grammar, rule: Rule) -> None:
    """Template -> one anchored regex over "word word ... " (every word followed by a space).

    Sets ``rule.regex`` and ``rule.groups`` (regex group -> (list, slot)); a
    number range becomes the pattern of any spoken number, checked by ``match_rule``.
    """
    groups: dict[str, tuple[str, str]] = {}

    def regex(node: Node) -> str:
        if isinstance(node, Word):
            return re.escape(node.text) + " "
        if isinstance(node, Seq):
            return "".join(regex(item) for item in node.items)
        if isinstance(node, Alt):
            return "(?:" + "|".join(regex(option) for option in node.options) + ")"
        if isinstance(node, Opt):
            return "(?:" + regex(node.item) + ")?"
        if isinstance(node, RuleRef):
            return regex(grammar.expansions[node.name])
        slot_list = grammar.lists[node.list_name]
        name = f"g{len(groups)}"
        groups[name] = (node.list_name, node.slot)
        if slot_list.values is None:
            return f"(?P<{name}>{numbers.NUMBER_PATTERN})"
        spoken = sorted(slot_list.values, key=len, reverse=True)
        return f"(?P<{name}>(?:" + "|".join(re.escape(s) + " " for s in spoken) + "))"

    def fillers(phrases: list[str]) -> str:
        if not phrases:
            return ""
        return "(?:" + "|".join(re.escape(p) + " " for p in sorted(phrases, key=len, reverse=True)) + ")*"

    rule.regex = re.compile(fillers(grammar.prefixes) + regex(rule.tree) + fillers(grammar.suffixes))
    rule.groups = groups
