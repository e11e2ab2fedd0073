"""Grammar files -> one validated ``Grammar``: the TOML documents merged in order, each key checked.

Grammar files are written by users, so every mistake must come back as one
sentence naming the file, the line (where it can be found) and the key, never
as a traceback or, worse, a sentence that silently never matches. This module
reads the documents' shape (keys, lists, templates) as they are added; the
checks that need the whole merged grammar (references, the slot contract)
are in ``checks``.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from typing import Any

from console.errors import UserError
from console.voice.grammar.checks import check_grammar
from console.voice.grammar.lists import SlotList
from console.voice.grammar.matcher import compile_rule
from console.voice.grammar.model import Grammar, Rule
from console.voice.grammar.templates import NAME, Node, TemplateError, parse_template
from console.voice.grammar.words import NUMBER_LIMIT, is_word, name_values

_TOP_KEYS = {"version", "normalize", "fillers", "stop_words", "expansions", "lists", "intents"}
_LIST_KEYS = {"values", "range", "scale", "text", "unit"}
_GROUP_KEYS = {"sentences", "slots"}


class Builder:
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
        """The error to raise for ``where`` in ``source``, with the line ``needle`` (or the key) is on."""
        line = line_of(self.docs.get(source, ""), needle or where.rsplit(".", 1)[-1])
        at = f", line {line}" if line else ""
        return UserError(f"grammar file {source}{at}: {where}: {what}")

    def add(self, text: str, source: str, user: bool) -> None:
        """Merge one TOML document; ``source`` names it in error messages, ``user`` rules go first."""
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
            if not phrase.split() or not all(is_word(w) for w in phrase.split()):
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
            if not NAME.fullmatch(name) or not isinstance(template, str):
                raise self.fail(source, f"expansions.{name}", "expected name = \"template\"", name)
            self._parse(template, source, f"expansions.{name}")
            self.expansion_text[name] = (template, source, f"expansions.{name}")

    def _add_lists(self, table: Any, source: str) -> None:
        for name, spec in self._table(table, source, "lists").items():
            where = f"lists.{name}"
            spec = self._table(spec, source, where)
            if not NAME.fullmatch(name):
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
            if not words or not all(is_word(w) for w in words.split()):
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
            if not NAME.fullmatch(intent):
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
        """The merged grammar, checked as a whole and compiled for matching; user rules are tried first."""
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
        check_grammar(grammar, self.expansion_text, self.list_sources, self.fail)
        for rule in grammar.rules:
            compile_rule(grammar, rule)
        return grammar



def line_of(text: str, needle: str) -> int | None:
    """The 1-based line of the first line containing ``needle`` (for error messages), if any."""
    if not needle:
        return None
    for number, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return number
    return None
