"""The checks on a merged grammar: every reference resolves, every word can match, every slot fits.

They run once the user's files and the built-in one are merged, because a
user's sentence may use a list or an expansion that another file defines.
Each failure names the file, line and key (through the builder's ``fail``),
so a grammar that loads is one the planner can trust: no sentence can produce
a canonical intent with slots the planner does not know.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from console.errors import UserError
from console.voice.grammar.slots import canonical_problem
from console.voice.grammar.templates import Alt, ListRef, Node, Opt, RuleRef, Word, walk

if TYPE_CHECKING:
    from console.voice.grammar.model import Grammar, Rule

#: ``fail(source, where, what, needle)`` -> the error to raise, pointing at the line ``needle`` is on.
Fail = Callable[[str, str, str, str | None], UserError]
#: Expansion name -> (its template, the file it came from, its key in that file).
Places = Mapping[str, tuple[str, str, str]]


def check_grammar(grammar: Grammar, expansion_text: Places, list_sources: Mapping[str, str], fail: Fail) -> None:
    """Raise the ``UserError`` for the first problem in ``grammar``; return when there is none."""
    _check_references(grammar, expansion_text, fail)
    _check_normalized_words(grammar, expansion_text, list_sources, fail)
    for rule in grammar.rules:
        _check_slots(grammar, rule, fail)


def _check_references(grammar: Grammar, expansion_text: Places, fail: Fail) -> None:
    """Every {list} and <expansion> exists, and no expansion refers to itself."""
    def check(tree: Node, source: str, where: str, text: str, seen: tuple[str, ...]) -> None:
        for node in walk(tree):
            if isinstance(node, ListRef) and node.list_name not in grammar.lists:
                raise fail(source, where, f"unknown list {{{node.list_name}}} in {text!r}", text)
            if isinstance(node, RuleRef):
                if node.name not in grammar.expansions:
                    raise fail(source, where, f"unknown expansion <{node.name}> in {text!r}", text)
                if node.name in seen:
                    raise fail(source, where, f"expansion <{node.name}> refers to itself", text)
                check(grammar.expansions[node.name], source, where, text, (*seen, node.name))

    for name, (text, source, where) in expansion_text.items():
        check(grammar.expansions[name], source, where, text, (name,))
    for rule in grammar.rules:
        source, where = rule.source.rsplit(": ", 1)
        check(rule.tree, source, where, rule.template, ())


def _check_normalized_words(grammar: Grammar, expansion_text: Places, list_sources: Mapping[str, str],
                            fail: Fail) -> None:
    """A word that [normalize] rewrites could never be matched: say which and what to write instead."""
    places = [(rule.tree, *rule.source.rsplit(": ", 1), rule.template) for rule in grammar.rules]
    places += [(grammar.expansions[name], source, where, text)
               for name, (text, source, where) in expansion_text.items()]
    for tree, source, where, text in places:
        for node in walk(tree):
            if isinstance(node, Word) and grammar.normalize(node.text) != node.text:
                raise fail(source, where, f"the word {node.text!r} is rewritten by [normalize] to "
                                          f"{grammar.normalize(node.text)!r}; write that instead", text)
    for slot_list in grammar.lists.values():
        for spoken in slot_list.values or {}:
            if grammar.normalize(spoken) != spoken:
                source = list_sources[slot_list.name]
                raise fail(source, f"lists.{slot_list.name}.values", f"{spoken!r} is rewritten by "
                           f"[normalize] to {grammar.normalize(spoken)!r}; write that instead", spoken)


def _check_slots(grammar: Grammar, rule: Rule, fail: Fail) -> None:
    """Every way through a template must give a canonical intent exactly its slots, with valid values."""
    for assignment in _slot_assignments(grammar, rule.tree):
        slots = {**rule.defaults, **dict(assignment)}
        problem = canonical_problem(rule.intent, slots)
        if problem:
            source, where = rule.source.rsplit(": ", 1)
            raise fail(source, where, problem, rule.template)


def _slot_assignments(grammar: Grammar, node: Node) -> set[frozenset[tuple[str, Any]]]:
    """The distinct slot settings a template can produce (numbers stand as one sample value)."""
    if isinstance(node, Word):
        return {frozenset()}
    if isinstance(node, ListRef):
        slot_list = grammar.lists[node.list_name]
        choices = slot_list.choices() if slot_list.values is not None else slot_list.representatives()[:1]
        return {frozenset({(node.slot, value)}) for _, value in choices}
    if isinstance(node, RuleRef):
        return _slot_assignments(grammar, grammar.expansions[node.name])
    if isinstance(node, Opt):
        return {frozenset()} | _slot_assignments(grammar, node.item)
    if isinstance(node, Alt):
        return set().union(*(_slot_assignments(grammar, option) for option in node.options))
    result = {frozenset()}
    for item in node.items:  # type: ignore[union-attr]
        parts = _slot_assignments(grammar, item)
        result = {a | b for a in result for b in parts}
    return result
