"""The loaded grammar: its rules and lists, and the one object every user of the grammar holds.

``Grammar`` is plain data (what the loader built from the files) with the
operations callers use as methods. Each method hands over to the module that
owns the idea (``matcher``, ``emitters``, ``sentences``, ``sampling``), so
this class stays the stable surface while the work lives where it can be read
on its own.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from console.intent import Intent
from console.voice.grammar import emitters, matcher, sampling, sentences
from console.voice.grammar.lists import SlotList
from console.voice.grammar.templates import Node
from console.voice.grammar.words import normalize_text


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
        return matcher.match(self, words)

    def interpretations(self, words: str) -> list[tuple[str, dict[str, Any], Rule]]:
        """Every rule that accepts ``words``, with its reading: more than one distinct reading is an ambiguity."""
        return matcher.interpretations(self, words)

    def stop_word(self, words: str) -> str | None:
        """The stop intent named by any stop word in ``words``; emergency wins over plain stop."""
        return matcher.stop_word(self, words)

    # ----------------------------------------------------------------- recognizer grammars

    def to_jsgf(self) -> str:
        """A JSGF grammar whose public ``<command>`` rule covers every sentence (pocketsphinx)."""
        return emitters.to_jsgf(self)

    def vocabulary(self) -> set[str]:
        """Every word a recognizer may have to produce (its dictionary must know them all)."""
        return emitters.vocabulary(self)

    def vosk_phrases(self, max_sentences: int = 5000) -> list[str]:
        """The vosk grammar: every sentence when there are few enough, else the words plus ``[unk]``."""
        return emitters.vosk_phrases(self, max_sentences)

    # ----------------------------------------------------------------- sizes and samples

    def sentence_count(self, full: bool = True, fillers: bool = False) -> int:
        """How many sentences the grammar spells out (``full=False``: each number range as one value)."""
        return sentences.sentence_count(self, full, fillers)

    def command_count(self) -> int:
        """The number of different commands: distinct sentences, each number range counted as one value."""
        return sentences.command_count(self)

    def examples(self, n: int | None = None, seed: int = 0) -> list[tuple[str, Intent]]:
        """Sentences with the intent each must parse to, for tests, corpora and the docs."""
        return sampling.examples(self, n, seed)

    def sentences_for_corpus(self, n: int = 100, seed: int = 0, fillers: bool = False) -> list[tuple[str, Intent]]:
        """A balanced sample of ``n`` distinct commands for the benchmark."""
        return sampling.sentences_for_corpus(self, n, seed, fillers)
