"""The one command grammar: ``commands.toml`` (plus the user's files) -> matcher, JSGF, vosk phrases.

Every spoken command the console understands is written once, as sentence
templates in a TOML data file, and everything that needs to know the commands
is generated from it: the text matcher behind ``intents.parse``, the JSGF
grammar pocketsphinx decodes against, the vosk phrase list, the recognizer
vocabulary, and example sentences (with the intent each must produce) for
tests and the voice benchmark. Keeping one source means a command added for
the matcher can never be missing from the recognizers, or the reverse.

Template syntax (a small subset of what hassil and JSGF share)::

    word            a literal word (lower case)
    [a | b]         optional, with alternatives
    (a | b)         required, one of the alternatives
    {list}          a slot list; the slot is named after the list
    {list:slot}     a slot list filling the slot ``slot``
    <name>          a reusable piece from the [expansions] table

A list either maps spoken forms to values (``values = {waist = "base"}``) or
is a number range spoken in words (``range = [1, 180]``, optional ``scale``
to convert units, e.g. centimetres -> millimetres, and ``text = true`` for
slots whose value is the digits as a string, e.g. pose "2").

The matcher accepts any spoken number where a range list stands, then checks
the range, so "turn the base left five hundred degrees" is rejected with a
reason instead of "no command matches". The recognizer grammars hold only the
numbers inside each range. The first template that matches wins; the user's
files are tried before the built-in one, and tests check that no built-in
sentence has two readings.

PURE: standard library and ``numbers`` only.
"""

from __future__ import annotations

import functools
import itertools
import os
import random
import re
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

from console.errors import UserError
from console.voice import numbers

if TYPE_CHECKING:
    from console.voice.intents import Intent

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")

#: The canonical directions a ``jog`` may have for each joint (the planner maps them to signs).
JOG_DIRECTIONS: dict[str, tuple[str, ...]] = {
    "base": ("left", "right"),
    "shoulder": ("up", "down"),
    "elbow": ("up", "down"),
    "wrist": ("up", "down"),
    "wrist_rotate": ("clockwise", "counterclockwise"),
    "gripper": ("open", "close"),
}

#: Canonical intents: the slot sets each may carry (outside checks rely on these exactly).
CANONICAL_SLOTS: dict[str, tuple[frozenset[str], ...]] = {
    name: tuple(frozenset(shape) for shape in shapes)
    for name, shapes in {
        "jog": [("joint", "direction", "degrees")],
        "move": [("direction", "mm")],
        "move_to": [("x", "y", "z"), ("x", "y", "z", "pitch")],
        "gripper": [("action",)],
        "goto_pose": [("pose",)],
        "save_pose": [("pose",)],
        "action": [("name",), ("name", "from_pose", "to_pose")],
        "speed": [("percent",), ("change",)],
        "stop": [()],
        "emergency_stop": [()],
        "resume": [()],
        "listen": [("state",)],
        "status": [()],
        "confirm": [()],
        "cancel": [()],
        "record": [("action", "sequence"), ("action",)],
        "play_sequence": [("sequence", "loops")],
    }.items()
}

#: Slots whose values form a closed set; anything else from a grammar file is an error.
CLOSED_VALUES: dict[tuple[str, str], tuple[str, ...]] = {
    ("jog", "joint"): JOINTS,
    ("move", "direction"): ("left", "right", "forward", "back", "up", "down"),
    ("gripper", "action"): ("open", "close"),
    ("speed", "change"): ("faster", "slower"),
    ("listen", "state"): ("on", "off"),
    ("record", "action"): ("start", "live", "step", "stop", "cancel"),
}

NUMERIC_SLOTS: dict[str, tuple[str, ...]] = {
    "jog": ("degrees",), "move": ("mm",), "move_to": ("x", "y", "z", "pitch"), "speed": ("percent",),
    "play_sequence": ("loops",),
}
TEXT_SLOTS: dict[str, tuple[str, ...]] = {
    "goto_pose": ("pose",), "save_pose": ("pose",), "action": ("name", "from_pose", "to_pose"),
    "record": ("sequence",), "play_sequence": ("sequence",),
}

#: The order slots are listed in (JSON output, readable lines); others follow in template order.
SLOT_ORDER = ("joint", "direction", "degrees", "mm", "x", "y", "z", "pitch", "action", "pose", "name",
              "from_pose", "to_pose", "sequence", "loops", "percent", "change", "state")

BUILTIN_FILE = "commands.toml"
NUMBER_LIMIT = 999  # recognizer grammars spell out every number in a range; keep them small
_WORD = re.compile(r"[^\W\d_][\w']*")  # a letter (any script: a vosk model may not be English), then letters


def _is_word(text: str) -> bool:
    """A lower-case word the grammar can hold: letters of any script, apostrophes inside."""
    return bool(_WORD.fullmatch(text)) and text == text.lower() and "_" not in text
_NAME = re.compile(r"[a-z][a-z0-9_]*")


# --------------------------------------------------------------------------- templates

@dataclass(frozen=True)
class Word:
    text: str


@dataclass(frozen=True)
class Seq:
    items: tuple[Node, ...]


@dataclass(frozen=True)
class Alt:
    options: tuple[Node, ...]


@dataclass(frozen=True)
class Opt:
    item: Node


@dataclass(frozen=True)
class ListRef:
    list_name: str
    slot: str


@dataclass(frozen=True)
class RuleRef:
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
            if not (_NAME.fullmatch(list_name) and _NAME.fullmatch(slot)):
                raise TemplateError(f"bad slot reference {token!r} in {text!r} (use {{list}} or {{list:slot}})")
            items.append(ListRef(list_name, slot))
        elif token.startswith("<"):
            name = token[1:-1].strip()
            if not _NAME.fullmatch(name):
                raise TemplateError(f"bad expansion reference {token!r} in {text!r}")
            items.append(RuleRef(name))
        else:
            if not _is_word(token):
                raise TemplateError(f"{token!r} in {text!r} is not a lower-case word")
            items.append(Word(token))
        pos += 1
    if not items:
        raise TemplateError(f"empty alternative in {text!r}")
    return (items[0] if len(items) == 1 else Seq(tuple(items))), pos


def _walk(node: Node) -> Iterator[Node]:
    yield node
    children: tuple[Node, ...] = ()
    if isinstance(node, Seq):
        children = node.items
    elif isinstance(node, Alt):
        children = node.options
    elif isinstance(node, Opt):
        children = (node.item,)
    for child in children:
        yield from _walk(child)


# --------------------------------------------------------------------------- grammar data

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
        if self.values is not None:
            return len(self.values)
        return self.range[1] - self.range[0] + 1  # type: ignore[index]


@dataclass
class Rule:
    """One sentence template of one intent, with the slots it sets when it does not say them."""

    intent: str
    template: str
    tree: Node
    defaults: dict[str, Any]
    source: str
    regex: re.Pattern[str] | None = None
    groups: dict[str, tuple[str, str]] = field(default_factory=dict)  # regex group -> (list, slot)


@dataclass
class Grammar:
    """The loaded, validated and compiled grammar. Build it with ``load_grammar``."""

    rules: list[Rule]
    lists: dict[str, SlotList]
    expansions: dict[str, Node]
    prefixes: list[str]
    suffixes: list[str]
    stop_words: dict[str, list[str]]
    normalize_map: dict[str, str]
    sources: list[str]

    # ----------------------------------------------------------------- matching

    def normalize(self, text: str) -> str:
        """Typed or recognized text -> the lower-case, space-separated words the grammar is written in."""
        return normalize_text(text, self.normalize_map)

    def match(self, words: str) -> tuple[str, dict[str, Any]] | str:
        """Normalized words -> (intent name, slots) of the first rule that fits, or why none does."""
        out_of_range: str | None = None
        for rule in self.rules:
            result = self._match_rule(rule, words)
            if isinstance(result, dict):
                return rule.intent, result
            out_of_range = out_of_range or result
        return out_of_range or f"no command matches {words!r}"

    def interpretations(self, words: str) -> list[tuple[str, dict[str, Any], Rule]]:
        """Every rule that accepts ``words``, with its reading: more than one distinct reading is an ambiguity."""
        readings = []
        for rule in self.rules:
            result = self._match_rule(rule, words)
            if isinstance(result, dict):
                readings.append((rule.intent, result, rule))
        return readings

    def _match_rule(self, rule: Rule, words: str) -> dict[str, Any] | str | None:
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
                value, problem = self.lists[list_name].value_of(spoken.strip())
            except ValueError:  # numbers.NUMBER_PATTERN and words_to_int agree (tested); never guess if not
                return None
            if problem:
                return problem
            slots[slot] = value
        return _ordered(slots)

    def stop_word(self, words: str) -> str | None:
        """The stop intent named by any stop word in ``words``; emergency wins over plain stop."""
        padded = f" {words} "
        for intent in ("emergency_stop", "stop"):
            if any(f" {phrase} " in padded for phrase in self.stop_words.get(intent, [])):
                return intent
        return None

    # ----------------------------------------------------------------- generation

    def to_jsgf(self) -> str:
        """A JSGF grammar whose public ``<command>`` rule covers every sentence (pocketsphinx)."""
        rules: dict[str, str] = {}
        command_refs = []
        for index, rule in enumerate(self.rules):
            name = f"{rule.intent}_{index}"
            rules[name] = self._jsgf(rule.tree)
            command_refs.append(f"<{name}>")
        for name, tree in self.expansions.items():
            rules[f"x_{name}"] = self._jsgf(tree)
        for name in self._used_lists():
            rules[f"list_{name}"] = _jsgf_list(self.lists[name])
        if any(self.lists[name].range for name in self._used_lists()):  # shared pieces of number rules
            rules["digit"] = " | ".join(numbers.ONES[1:])
            rules["n1_99"] = " | ".join(_jsgf_below_100(1, 99))
        body = "(" + " | ".join(command_refs) + ")"
        if self.prefixes:
            rules["filler_prefix"] = " | ".join(self.prefixes)
            body = f"[<filler_prefix>] {body}"
        if self.suffixes:
            rules["filler_suffix"] = " | ".join(self.suffixes)
            body = f"{body} [<filler_suffix>]"
        lines = ["#JSGF V1.0;", "", "grammar armconsole;", "", f"public <command> = {body};", ""]
        lines += [f"<{name}> = {expansion};" for name, expansion in rules.items()]
        return "\n".join(lines) + "\n"

    def _jsgf(self, node: Node) -> str:
        if isinstance(node, Word):
            return node.text
        if isinstance(node, Seq):
            return " ".join(self._jsgf(item) for item in node.items)
        if isinstance(node, Alt):
            return "(" + " | ".join(self._jsgf(option) for option in node.options) + ")"
        if isinstance(node, Opt):
            return "[" + self._jsgf(node.item) + "]"
        if isinstance(node, ListRef):
            return f"<list_{node.list_name}>"
        return f"<x_{node.name}>"

    def _used_lists(self) -> list[str]:
        trees = [rule.tree for rule in self.rules] + list(self.expansions.values())
        used = {n.list_name for tree in trees for n in _walk(tree) if isinstance(n, ListRef)}
        return sorted(used)

    def vocabulary(self) -> set[str]:
        """Every word a recognizer may have to produce (its dictionary must know them all)."""
        jsgf = self.to_jsgf()
        body = jsgf.split("grammar armconsole;", 1)[1]
        body = re.sub(r"<[^<>]*>|public|[=;|()\[\]]", " ", body)
        return set(body.split())

    def vosk_phrases(self, max_sentences: int = 5000) -> list[str]:
        """The vosk grammar: every sentence when there are few enough, else the words plus ``[unk]``.

        With ranges and coordinates the sentence count is astronomical, so the
        default grammar yields the word list; the matcher then decides whether
        what vosk heard is a command.
        """
        if self.sentence_count(full=True, fillers=True) <= max_sentences:
            sentences = {" ".join(words) for words, _ in self._expand_all(fillers=True, full=True)}
            return sorted(sentences)
        return sorted(self.vocabulary()) + ["[unk]"]

    def sentence_count(self, full: bool = True, fillers: bool = False) -> int:
        """How many sentences the grammar spells out (duplicates across templates counted twice).

        ``full=False`` counts each number range as one value: the number of
        *different commands* rather than of different amounts.
        """
        total = sum(self._count(rule.tree, full) for rule in self.rules)
        if fillers:
            total *= (len(self.prefixes) + 1) * (len(self.suffixes) + 1)
        return total

    def command_count(self) -> int:
        """The number of different commands: distinct sentences, each number range counted as one value."""
        one_each = {name: SlotList(name, range=(sl.range[0], sl.range[0])) if sl.range else sl
                    for name, sl in self.lists.items()}
        single = Grammar(self.rules, one_each, self.expansions, [], [], {}, {}, [])
        return len({" ".join(words) for rule in self.rules for words, _ in single._expand(rule.tree, False)})

    def _count(self, node: Node, full: bool) -> int:
        if isinstance(node, Word):
            return 1
        if isinstance(node, Seq):
            return functools.reduce(lambda acc, item: acc * self._count(item, full), node.items, 1)
        if isinstance(node, Alt):
            return sum(self._count(option, full) for option in node.options)
        if isinstance(node, Opt):
            return 1 + self._count(node.item, full)
        if isinstance(node, ListRef):
            slot_list = self.lists[node.list_name]
            return slot_list.size() if (full or slot_list.values is not None) else 1
        return self._count(self.expansions[node.name], full)

    def examples(self, n: int | None = None, seed: int = 0) -> list[tuple[str, Intent]]:
        """Sentences with the intent each must parse to, for tests, corpora and the docs.

        ``n=None``: a covering set, every template with every list value at
        least once where the template is small (ranges by their ends and
        middle), else a random sample of it. ``n``: that many distinct
        sentences, drawn evenly across templates, some with fillers.
        """
        from console.voice.intents import Intent  # intents imports this module

        rng = random.Random(seed)
        found: dict[str, Intent] = {}
        if n is None:
            for rule in self.rules:
                for words, slots in self._rule_examples(rule, rng, per_rule=40):
                    sentence = " ".join(words)
                    found.setdefault(sentence, Intent(rule.intent, slots, 1.0, sentence))
            return list(found.items())
        attempts = 0
        while len(found) < n and attempts < 50 * n:
            rule = self.rules[attempts % len(self.rules)]
            attempts += 1
            words, slots = self._random(rule.tree, rng)
            before, after = self._random_fillers(rng)
            words = before + words + after
            sentence = " ".join(words)
            found.setdefault(sentence, Intent(rule.intent, _ordered({**rule.defaults, **slots}), 1.0, sentence))
        return list(found.items())

    def sentences_for_corpus(self, n: int = 100, seed: int = 0, fillers: bool = False) -> list[tuple[str, Intent]]:
        """A balanced sample of ``n`` distinct commands for the benchmark.

        Intents take turns, so jog and move (thousands of sentences) cannot
        crowd out cancel (four); an intent that runs out of sentences drops out.
        """
        from console.voice.intents import Intent  # intents imports this module

        rng = random.Random(seed)
        by_intent: dict[str, list[Rule]] = {}
        for rule in self.rules:
            by_intent.setdefault(rule.intent, []).append(rule)
        pools: list[list[tuple[str, Intent]]] = []
        for rules in by_intent.values():
            pool: dict[str, Intent] = {}
            for _ in range(10 * n):
                if len(pool) >= n:
                    break
                rule = rng.choice(rules)
                words, slots = self._random(rule.tree, rng)
                if fillers:
                    before, after = self._random_fillers(rng)
                    words = before + words + after
                sentence = " ".join(words)
                pool.setdefault(sentence, Intent(rule.intent, _ordered({**rule.defaults, **slots}), 1.0, sentence))
            pools.append(list(pool.items()))
        taken: dict[str, Intent] = {}
        for turn in range(n):
            for pool in pools:
                if turn < len(pool) and len(taken) < n:
                    taken.setdefault(*pool[turn])
        return list(taken.items())

    def _random_fillers(self, rng: random.Random) -> tuple[list[str], list[str]]:
        before = rng.choice(self.prefixes).split() if self.prefixes and rng.random() < 0.15 else []
        after = rng.choice(self.suffixes).split() if self.suffixes and rng.random() < 0.15 else []
        return before, after

    def _rule_examples(self, rule: Rule, rng: random.Random, per_rule: int) -> list[tuple[list[str], dict]]:
        if self._count_representative(rule.tree) <= per_rule:
            pairs = list(self._expand(rule.tree, representative=True))
        else:
            pairs = [self._random(rule.tree, rng) for _ in range(per_rule)]
        return [(words, _ordered({**rule.defaults, **slots})) for words, slots in pairs]

    def _count_representative(self, node: Node) -> int:
        if isinstance(node, ListRef):
            return len(self.lists[node.list_name].representatives())
        if isinstance(node, Seq):
            return functools.reduce(lambda acc, item: acc * self._count_representative(item), node.items, 1)
        if isinstance(node, Alt):
            return sum(self._count_representative(option) for option in node.options)
        if isinstance(node, Opt):
            return 1 + self._count_representative(node.item)
        if isinstance(node, RuleRef):
            return self._count_representative(self.expansions[node.name])
        return 1

    def _expand(self, node: Node, representative: bool) -> Iterator[tuple[list[str], dict]]:
        """Every (words, slots) the node can produce; ranges by representatives or in full."""
        if isinstance(node, Word):
            yield [node.text], {}
        elif isinstance(node, Seq):
            parts = [list(self._expand(item, representative)) for item in node.items]
            for combo in itertools.product(*parts):
                words: list[str] = []
                slots: dict = {}
                for part_words, part_slots in combo:
                    words += part_words
                    slots.update(part_slots)
                yield words, slots
        elif isinstance(node, Alt):
            for option in node.options:
                yield from self._expand(option, representative)
        elif isinstance(node, Opt):
            yield [], {}
            yield from self._expand(node.item, representative)
        elif isinstance(node, ListRef):
            slot_list = self.lists[node.list_name]
            choices = slot_list.representatives() if representative else slot_list.choices()
            for spoken, value in choices:
                yield spoken.split(), {node.slot: value}
        else:
            yield from self._expand(self.expansions[node.name], representative)

    def _expand_all(self, fillers: bool, full: bool) -> Iterator[tuple[list[str], dict]]:
        befores = [[]] + [p.split() for p in self.prefixes] if fillers else [[]]
        afters = [[]] + [s.split() for s in self.suffixes] if fillers else [[]]
        for rule in self.rules:
            for words, slots in self._expand(rule.tree, representative=not full):
                for before in befores:
                    for after in afters:
                        yield before + words + after, slots

    def _random(self, node: Node, rng: random.Random) -> tuple[list[str], dict]:
        if isinstance(node, Word):
            return [node.text], {}
        if isinstance(node, Seq):
            words: list[str] = []
            slots: dict = {}
            for item in node.items:
                part_words, part_slots = self._random(item, rng)
                words += part_words
                slots.update(part_slots)
            return words, slots
        if isinstance(node, Alt):
            return self._random(rng.choice(node.options), rng)
        if isinstance(node, Opt):
            return self._random(node.item, rng) if rng.random() < 0.5 else ([], {})
        if isinstance(node, ListRef):
            slot_list = self.lists[node.list_name]
            if slot_list.values is not None:
                spoken, value = rng.choice(list(slot_list.values.items()))
            else:
                number = rng.randint(*slot_list.range)  # type: ignore[misc]
                spoken, value = numbers.int_to_words(number), slot_list.number_value(number)
            return spoken.split(), {node.slot: value}
        return self._random(self.expansions[node.name], rng)


def normalize_text(text: str, replacements: Mapping[str, str]) -> str:
    """Lower case, punctuation and hyphens out, "20mm" split, then the [normalize] word replacements."""
    text = text.lower().replace("_", " ").replace("%", " percent ")
    text = re.sub(r"(?<=[0-9])(?=[^\W\d_])|(?<=[^\W\d_])(?=[0-9])", " ", text)  # "20mm"
    text = re.sub(r"(?<!\w)-(?=[0-9])", " -", text)   # keep "-50" a negative number ...
    text = re.sub(r"-(?![0-9])|(?<=\w)-", " ", text)  # ... every other hyphen separates words
    text = re.sub(r"[^\w\s'-]|_|(?<!\w)'|'(?!\w)", " ", text)
    words = " ".join(text.split())
    for old, new in replacements.items():
        words = re.sub(rf"(?<![\w']){re.escape(old)}(?![\w'])", new, words)
    return " ".join(words.split())


def _ordered(slots: Mapping[str, Any]) -> dict[str, Any]:
    """Slots in SLOT_ORDER, so output reads the same whichever template matched."""
    rank = {name: index for index, name in enumerate(SLOT_ORDER)}
    return dict(sorted(slots.items(), key=lambda item: rank.get(item[0], len(rank))))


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


# --------------------------------------------------------------------------- loading

def user_grammar_files(configured: Iterable[str | os.PathLike[str]] = ()) -> list[Path]:
    """The user's grammar files: those the config names (which must exist), then the XDG one if present."""
    files = []
    for name in configured:
        path = Path(name).expanduser()
        if not path.is_file():
            raise UserError(f"grammar file {path} (config [voice] grammar_files) does not exist")
        files.append(path)
    home = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    default = home / "armconsole" / BUILTIN_FILE
    if default.is_file() and default not in files:
        files.append(default)
    return files


@functools.lru_cache(maxsize=1)
def default_grammar() -> Grammar:
    """The built-in grammar, loaded once per process."""
    return load_grammar()


def load_grammar(extra: Iterable[Path | str] = (), builtin: bool = True,
                 names: Mapping[str, Iterable[str]] | None = None) -> Grammar:
    """The built-in ``commands.toml`` extended by ``extra`` files; user sentences are tried first.

    ``builtin=False`` loads only ``extra``: a grammar in another language for
    a non-English vosk model, say. ``names`` adds values only known at run
    time to value lists, e.g. ``{"pose_name": pose_store.names()}`` so a pose
    saved from the keyboard as "tray_2" can be called by voice as "tray two"
    (see ``name_values``). Raises ``UserError`` naming the file, the line
    (where it can be found) and the key for anything wrong in a file.
    """
    builder = _Builder()
    if builtin:
        text = resources.files("console.voice").joinpath(BUILTIN_FILE).read_text(encoding="utf-8")
        builder.add(text, f"built-in {BUILTIN_FILE}", user=False)
    for path in extra:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise UserError(f"cannot read grammar file {path}: {err.strerror or err}") from err
        builder.add(text, str(path), user=True)
    for list_name, values in (names or {}).items():
        builder.add_names(list_name, values)
    return builder.build()


def name_values(names: Iterable[str], replacements: Mapping[str, str] | None = None) -> dict[str, str]:
    """Names (of saved poses, say) -> {spoken form: name} for those that can be spoken as words.

    "tray_2" is spoken "tray two", "Pick-Spot" "pick spot"; names that are
    only digits are left out (``pose_number`` says them), and so are names
    with characters no one can say.
    """
    spoken: dict[str, str] = {}
    for name in names:
        words = normalize_text(name, replacements or {}).split()
        words = [numbers.int_to_words(int(w)) if w.isdigit() and int(w) <= NUMBER_LIMIT else w for w in words]
        phrase = " ".join(words)
        if words and not name.strip().isdigit() and all(_is_word(w) for w in phrase.split()):
            spoken.setdefault(phrase, name)
    return spoken


_TOP_KEYS = {"version", "normalize", "fillers", "stop_words", "expansions", "lists", "intents"}
_LIST_KEYS = {"values", "range", "scale", "text", "unit"}
_GROUP_KEYS = {"sentences", "slots"}


class _Builder:
    """Merges grammar documents in order and validates them, each error pointing into its file."""

    def __init__(self) -> None:
        self.lists: dict[str, SlotList] = {}
        self.list_sources: dict[str, str] = {}
        self.expansion_text: dict[str, tuple[str, str, str]] = {}   # name -> (template, source, doc)
        self.groups: list[tuple[str, dict, str, str, bool]] = []     # (intent, group, where, doc, user)
        self.prefixes: list[str] = []
        self.suffixes: list[str] = []
        self.stop_words: dict[str, list[str]] = {"stop": [], "emergency_stop": []}
        self.normalize_map: dict[str, str] = {}
        self.sources: list[str] = []
        self.docs: dict[str, str] = {}

    def fail(self, source: str, where: str, what: str, needle: str | None = None) -> UserError:
        line = _line_of(self.docs.get(source, ""), needle or where.rsplit(".", 1)[-1])
        at = f", line {line}" if line else ""
        return UserError(f"grammar file {source}{at}: {where}: {what}")

    def add(self, text: str, source: str, user: bool) -> None:
        self.docs[source] = text
        self.sources.append(source)
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise UserError(f"grammar file {source}: not valid TOML: {err}") from err
        unknown = set(doc) - _TOP_KEYS
        if unknown:
            key = sorted(unknown)[0]
            raise self.fail(source, key, f"unknown key (expected one of {', '.join(sorted(_TOP_KEYS))})", key)
        self._add_normalize(doc.get("normalize", {}), source)
        self._add_fillers(doc.get("fillers", {}), source)
        self._add_stop_words(doc.get("stop_words", {}), source)
        self._add_expansions(doc.get("expansions", {}), source)
        self._add_lists(doc.get("lists", {}), source)
        self._add_intents(doc.get("intents", {}), source, user)

    def _phrases(self, value: Any, source: str, where: str) -> list[str]:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(source, where, "expected a list of phrases (strings)")
        for phrase in value:
            if not phrase.split() or not all(_is_word(w) for w in phrase.split()):
                raise self.fail(source, where, f"{phrase!r} is not lower-case words", phrase)
        return [" ".join(p.split()) for p in value]

    def _table(self, value: Any, source: str, where: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(source, where, "expected a table")
        return value

    def _add_normalize(self, table: Any, source: str) -> None:
        for old, new in self._table(table, source, "normalize").items():
            if not isinstance(new, str):
                raise self.fail(source, f"normalize.{old}", "expected a string", old)
            self.normalize_map[old.lower()] = new.lower()

    def _add_fillers(self, table: Any, source: str) -> None:
        table = self._table(table, source, "fillers")
        for key, value in table.items():
            if key not in ("prefix", "suffix"):
                raise self.fail(source, f"fillers.{key}", "unknown key (expected prefix or suffix)", key)
            target = self.prefixes if key == "prefix" else self.suffixes
            target += [p for p in self._phrases(value, source, f"fillers.{key}") if p not in target]

    def _add_stop_words(self, table: Any, source: str) -> None:
        for key, value in self._table(table, source, "stop_words").items():
            if key not in self.stop_words:
                raise self.fail(source, f"stop_words.{key}", "unknown key (expected stop or emergency_stop)", key)
            self.stop_words[key] += self._phrases(value, source, f"stop_words.{key}")

    def _add_expansions(self, table: Any, source: str) -> None:
        for name, template in self._table(table, source, "expansions").items():
            if not _NAME.fullmatch(name) or not isinstance(template, str):
                raise self.fail(source, f"expansions.{name}", "expected name = \"template\"", name)
            self._parse(template, source, f"expansions.{name}")
            self.expansion_text[name] = (template, source, f"expansions.{name}")

    def _add_lists(self, table: Any, source: str) -> None:
        for name, spec in self._table(table, source, "lists").items():
            where = f"lists.{name}"
            spec = self._table(spec, source, where)
            if not _NAME.fullmatch(name):
                raise self.fail(source, where, "list names are lower-case letters, digits and _", name)
            unknown = set(spec) - _LIST_KEYS
            if unknown:
                raise self.fail(source, where, f"unknown key {sorted(unknown)[0]!r} "
                                f"(expected {', '.join(sorted(_LIST_KEYS))})", sorted(unknown)[0])
            existing = self.lists.get(name)
            self.list_sources[name] = source
            if "values" in spec:
                values = self._values(spec["values"], source, where)
                if existing is not None and existing.values is None:
                    raise self.fail(source, where, "cannot add values to a number-range list", name)
                if existing is not None:
                    existing.values.update(values)  # type: ignore[union-attr]
                    continue
                self.lists[name] = SlotList(name, values=values, unit=self._unit(spec, source, where))
            elif "range" in spec:
                self.lists[name] = self._range_list(name, spec, source, where)
            else:
                raise self.fail(source, where, "a list needs either values = {...} or range = [low, high]", name)

    def _values(self, raw: Any, source: str, where: str) -> dict[str, str | int]:
        if not isinstance(raw, dict) or not raw:
            raise self.fail(source, f"{where}.values", "expected a table of \"spoken words\" = value")
        values: dict[str, str | int] = {}
        for spoken, value in raw.items():
            words = " ".join(spoken.split())
            if not words or not all(_is_word(w) for w in words.split()):
                raise self.fail(source, f"{where}.values", f"{spoken!r} is not lower-case words", spoken)
            if isinstance(value, bool) or not isinstance(value, (str, int)):
                raise self.fail(source, f"{where}.values", f"the value of {spoken!r} must be a string or an integer",
                                spoken)
            values[words] = value
        return values

    def _unit(self, spec: dict, source: str, where: str) -> str:
        unit = spec.get("unit", "")
        if not isinstance(unit, str):
            raise self.fail(source, f"{where}.unit", "expected a string", "unit")
        return unit

    def _range_list(self, name: str, spec: dict, source: str, where: str) -> SlotList:
        bounds = spec["range"]
        if (not isinstance(bounds, list) or len(bounds) != 2 or not all(type(b) is int for b in bounds)
                or bounds[0] > bounds[1]):
            raise self.fail(source, f"{where}.range", "expected [low, high], two integers with low <= high", "range")
        if not -NUMBER_LIMIT <= bounds[0] <= bounds[1] <= NUMBER_LIMIT:
            raise self.fail(source, f"{where}.range", f"numbers are limited to -{NUMBER_LIMIT}..{NUMBER_LIMIT}",
                            "range")
        scale = spec.get("scale", 1)
        if type(scale) is not int or scale < 1:
            raise self.fail(source, f"{where}.scale", "expected a positive integer", "scale")
        text = spec.get("text", False)
        if not isinstance(text, bool):
            raise self.fail(source, f"{where}.text", "expected true or false", "text")
        return SlotList(name, range=(bounds[0], bounds[1]), scale=scale, text=text,
                        unit=self._unit(spec, source, where))

    def _add_intents(self, table: Any, source: str, user: bool) -> None:
        for intent, groups in self._table(table, source, "intents").items():
            where = f"intents.{intent}"
            if not _NAME.fullmatch(intent):
                raise self.fail(source, where, "intent names are lower-case letters, digits and _", intent)
            if not isinstance(groups, list) or not all(isinstance(g, dict) for g in groups):
                raise self.fail(source, where, f"expected [[intents.{intent}]] tables", intent)
            for index, group in enumerate(groups):
                at = f"{where}[{index}]"
                unknown = set(group) - _GROUP_KEYS
                if unknown:
                    raise self.fail(source, at, f"unknown key {sorted(unknown)[0]!r} (expected sentences, slots)",
                                    sorted(unknown)[0])
                sentences = group.get("sentences")
                if not isinstance(sentences, list) or not sentences or not all(isinstance(s, str) for s in sentences):
                    raise self.fail(source, at, "sentences must be a non-empty list of templates", intent)
                slots = group.get("slots", {})
                if not isinstance(slots, dict) or not all(
                        isinstance(v, (str, int)) and not isinstance(v, bool) for v in slots.values()):
                    raise self.fail(source, f"{at}.slots", "expected a table of slot = string or integer", "slots")
                for number, sentence in enumerate(sentences):
                    self._parse(sentence, source, f"{at}.sentences[{number}]")
                self.groups.append((intent, group, at, source, user))

    def _parse(self, template: str, source: str, where: str) -> Node:
        try:
            return parse_template(template)
        except TemplateError as err:
            raise self.fail(source, where, str(err), template) from err

    def add_names(self, list_name: str, names: Iterable[str]) -> None:
        """Run-time values for a value list; unspeakable names are skipped, never an error."""
        slot_list = self.lists.get(list_name)
        if slot_list is None or slot_list.values is None:
            raise UserError(f"grammar: no value list named {list_name!r} to add names to")
        for phrase, name in name_values(names, self.normalize_map).items():
            slot_list.values.setdefault(phrase, name)

    def build(self) -> Grammar:
        if not self.groups:
            raise UserError(f"grammar ({', '.join(self.sources) or 'no files'}) has no sentences: "
                            "add [[intents.NAME]] tables with sentences = [...]")
        expansions = {name: self._parse(text, source, where)
                      for name, (text, source, where) in self.expansion_text.items()}
        user_rules, builtin_rules = [], []
        for intent, group, where, source, user in self.groups:
            for number, sentence in enumerate(group["sentences"]):
                rule = Rule(intent, sentence, self._parse(sentence, source, f"{where}.sentences[{number}]"),
                            dict(group.get("slots", {})), f"{source}: {where}.sentences[{number}]")
                (user_rules if user else builtin_rules).append(rule)
        grammar = Grammar(
            rules=user_rules + builtin_rules, lists=self.lists, expansions=expansions,
            prefixes=self.prefixes, suffixes=self.suffixes, stop_words=self.stop_words,
            normalize_map=dict(sorted(self.normalize_map.items(), key=lambda kv: -len(kv[0]))),
            sources=self.sources,
        )
        self._check_references(grammar)
        self._check_normalized_words(grammar)
        for rule in grammar.rules:
            self._check_slots(grammar, rule)
            _compile(grammar, rule)
        return grammar

    def _rule_fail(self, rule: Rule, what: str) -> UserError:
        source, where = rule.source.rsplit(": ", 1)
        return self.fail(source, where, what, rule.template)

    def _check_references(self, grammar: Grammar) -> None:
        def check(tree: Node, source: str, where: str, text: str, seen: tuple[str, ...]) -> None:
            for node in _walk(tree):
                if isinstance(node, ListRef) and node.list_name not in grammar.lists:
                    raise self.fail(source, where, f"unknown list {{{node.list_name}}} in {text!r}", text)
                if isinstance(node, RuleRef):
                    if node.name not in grammar.expansions:
                        raise self.fail(source, where, f"unknown expansion <{node.name}> in {text!r}", text)
                    if node.name in seen:
                        raise self.fail(source, where, f"expansion <{node.name}> refers to itself", text)
                    check(grammar.expansions[node.name], source, where, text, (*seen, node.name))

        for name, (text, source, where) in self.expansion_text.items():
            check(grammar.expansions[name], source, where, text, (name,))
        for rule in grammar.rules:
            source, where = rule.source.rsplit(": ", 1)
            check(rule.tree, source, where, rule.template, ())

    def _check_normalized_words(self, grammar: Grammar) -> None:
        """A word that [normalize] rewrites could never be matched: say which and what to write instead."""
        places = [(rule.tree, *rule.source.rsplit(": ", 1), rule.template) for rule in grammar.rules]
        places += [(grammar.expansions[name], source, where, text)
                   for name, (text, source, where) in self.expansion_text.items()]
        for tree, source, where, text in places:
            for node in _walk(tree):
                if isinstance(node, Word) and grammar.normalize(node.text) != node.text:
                    raise self.fail(source, where, f"the word {node.text!r} is rewritten by [normalize] to "
                                                   f"{grammar.normalize(node.text)!r}; write that instead", text)
        for slot_list in grammar.lists.values():
            for spoken in slot_list.values or {}:
                if grammar.normalize(spoken) != spoken:
                    source = self.list_sources[slot_list.name]
                    raise self.fail(source, f"lists.{slot_list.name}.values", f"{spoken!r} is rewritten by "
                                    f"[normalize] to {grammar.normalize(spoken)!r}; write that instead", spoken)

    def _check_slots(self, grammar: Grammar, rule: Rule) -> None:
        """Every way through a template must give a canonical intent exactly its slots, with valid values."""
        for assignment in _slot_assignments(grammar, rule.tree):
            slots = {**rule.defaults, **dict(assignment)}
            problem = _canonical_problem(rule.intent, slots)
            if problem:
                raise self._rule_fail(rule, problem)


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


def _canonical_problem(intent: str, slots: Mapping[str, Any]) -> str | None:
    """Why these slots are wrong for a canonical intent, or None (unknown intents are the user's own)."""
    shapes = CANONICAL_SLOTS.get(intent)
    if shapes is None:
        return None
    if frozenset(slots) not in shapes:
        expected = " or ".join("{" + ", ".join(sorted(s)) + "}" for s in shapes)
        return f"intent {intent} needs the slots {expected}, this sentence gives {{{', '.join(sorted(slots))}}}"
    for slot, value in slots.items():
        allowed = CLOSED_VALUES.get((intent, slot))
        if allowed is not None and value not in allowed:
            return f"{intent} {slot} {value!r} is not one of {', '.join(allowed)}"
        if slot in NUMERIC_SLOTS.get(intent, ()) and (isinstance(value, bool) or not isinstance(value, int)):
            return f"{intent} {slot} must be a number, not {value!r}"
        if slot in TEXT_SLOTS.get(intent, ()) and not isinstance(value, str):
            return f"{intent} {slot} must be text, not {value!r}"
    if intent == "jog" and slots["direction"] not in JOG_DIRECTIONS[slots["joint"]]:
        return (f"jog direction {slots['direction']!r} does not fit the {slots['joint']} "
                f"(use {' or '.join(JOG_DIRECTIONS[slots['joint']])})")
    return None


def _compile(grammar: Grammar, rule: Rule) -> None:
    """Template -> one anchored regex over "word word ... " (every word followed by a space)."""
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


def _line_of(text: str, needle: str) -> int | None:
    """The 1-based line of the first line containing ``needle`` (for error messages), if any."""
    if not needle:
        return None
    for number, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return number
    return None
