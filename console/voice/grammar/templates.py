"""Sentence templates: the small pattern language grammar files are written in, parsed to a tree.

Template syntax (a small subset of what hassil and JSGF share)::

    word            a literal word (lower case)
    [a | b]         optional, with alternatives
    (a | b)         required, one of the alternatives
    {list}          a slot list; the slot is named after the list
    {list:slot}     a slot list filling the slot ``slot``
    <name>          a reusable piece from the [expansions] table

Everything else (the matcher's regexes, the JSGF, sentence sampling) walks the
tree this module builds, so the syntax is parsed in exactly one place and a
mistake in a user's file is reported once, with what is wrong.

PURE: standard library only.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Union

from console.voice.grammar.words import is_word

#: The names of lists, slots, expansions and intents: lower-case letters, digits and ``_``.
NAME = re.compile(r"[a-z][a-z0-9_]*")


@dataclass(frozen=True)
class Word:
    """A literal word."""

    text: str


@dataclass(frozen=True)
class Seq:
    """Items said one after the other."""

    items: tuple[Node, ...]


@dataclass(frozen=True)
class Alt:
    """Exactly one of the options."""

    options: tuple[Node, ...]


@dataclass(frozen=True)
class Opt:
    """The item, or nothing."""

    item: Node


@dataclass(frozen=True)
class ListRef:
    """One value of the slot list ``list_name``, filling ``slot``."""

    list_name: str
    slot: str


@dataclass(frozen=True)
class RuleRef:
    """The expansion ``name`` from the [expansions] table."""

    name: str


Node = Union[Word, Seq, Alt, Opt, ListRef, RuleRef]


class TemplateError(ValueError):
    """A sentence template that cannot be parsed; the loader adds the file and key."""


_TOKEN = re.compile(r"\{[^{}]*\}|<[^<>]*>|[\[\]()|]|[^\s\[\]()|{}<>]+")


def parse_template(text: str) -> Node:
    """Parse one template string into a tree; raise ``TemplateError`` saying what is wrong."""
    tokens = _TOKEN.findall(text)
    if "".join(tokens) != "".join(text.split()):
        raise TemplateError(f"stray '{{', '}}', '<' or '>' in {text!r}")
    node, pos = _parse_alternatives(tokens, 0, text)
    if pos != len(tokens):
        raise TemplateError(f"unbalanced {tokens[pos]!r} in {text!r}")
    return node


def _parse_alternatives(tokens: list[str], pos: int, text: str) -> tuple[Node, int]:
    options = []
    while True:
        seq, pos = _parse_sequence(tokens, pos, text)
        options.append(seq)
        if pos < len(tokens) and tokens[pos] == "|":
            pos += 1
            continue
        break
    return (options[0] if len(options) == 1 else Alt(tuple(options))), pos


def _parse_sequence(tokens: list[str], pos: int, text: str) -> tuple[Node, int]:
    items: list[Node] = []
    while pos < len(tokens) and tokens[pos] not in ("|", ")", "]"):
        token = tokens[pos]
        if token in ("(", "["):
            closer = ")" if token == "(" else "]"
            inner, pos = _parse_alternatives(tokens, pos + 1, text)
            if pos >= len(tokens) or tokens[pos] != closer:
                raise TemplateError(f"unbalanced {token!r} in {text!r}")
            items.append(Opt(inner) if token == "[" else inner)
        elif token.startswith("{"):
            list_name, _, slot = token[1:-1].strip().partition(":")
            list_name, slot = list_name.strip(), (slot.strip() or list_name.strip())
            if not (NAME.fullmatch(list_name) and NAME.fullmatch(slot)):
                raise TemplateError(f"bad slot reference {token!r} in {text!r} (use {{list}} or {{list:slot}})")
            items.append(ListRef(list_name, slot))
        elif token.startswith("<"):
            name = token[1:-1].strip()
            if not NAME.fullmatch(name):
                raise TemplateError(f"bad expansion reference {token!r} in {text!r}")
            items.append(RuleRef(name))
        else:
            if not is_word(token):
                raise TemplateError(f"{token!r} in {text!r} is not a lower-case word")
            items.append(Word(token))
        pos += 1
    if not items:
        raise TemplateError(f"empty alternative in {text!r}")
    return (items[0] if len(items) == 1 else Seq(tuple(items))), pos


def walk(node: Node) -> Iterator[Node]:
    """The node and every node below it, depth first (expansion references are not followed)."""
    yield node
    children: tuple[Node, ...] = ()
    if isinstance(node, Seq):
        children = node.items
    elif isinstance(node, Alt):
        children = node.options
    elif isinstance(node, Opt):
        children = (node.item,)
    for child in children:
        yield from walk(child)
