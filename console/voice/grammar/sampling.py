"""Example sentences with the intent each must parse to: for tests, the voice benchmark and the docs.

Because the examples come from the same templates as the matcher and the
recognizer grammars, a test that parses every example back to its own intent
checks the whole grammar, and a benchmark corpus can never ask for a sentence
the console does not know. Sampling is seeded, so a corpus is reproducible.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import random
from typing import TYPE_CHECKING

from console.intent import Intent
from console.voice.grammar.sentences import count_representative, expand, random_sentence
from console.voice.grammar.slots import ordered_slots

if TYPE_CHECKING:
    from console.voice.grammar.model import Grammar, Rule


def examples(grammar: Grammar, n: int | None = None, seed: int = 0) -> list[tuple[str, Intent]]:
    """Sentences with the intent each must parse to, for tests, corpora and the docs.

    ``n=None``: a covering set, every template with every list value at
    least once where the template is small (ranges by their ends and
    middle), else a random sample of it. ``n``: that many distinct
    sentences, drawn evenly across templates, some with fillers.
    """
    rng = random.Random(seed)
    found: dict[str, Intent] = {}
    if n is None:
        for rule in grammar.rules:
            for words, slots in _rule_examples(grammar, rule, rng, per_rule=40):
                sentence = " ".join(words)
                found.setdefault(sentence, Intent(rule.intent, slots, 1.0, sentence))
        return list(found.items())
    # One random stream per rule, seeded by the rule itself: adding or changing a command does not re-sample
    # the sentences of the others (the recognizer's n-gram is trained on this sample; a grammar change once
    # re-sampled the amounts it knew and "twenty degrees" was heard as "twenty three").
    streams = [random.Random(f"{seed}:{rule.intent}:{rule.template}") for rule in grammar.rules]
    attempts = 0
    while len(found) < n and attempts < 50 * n:
        index = attempts % len(grammar.rules)
        rule, rng = grammar.rules[index], streams[index]
        attempts += 1
        words, slots = random_sentence(grammar, rule.tree, rng)
        before, after = _random_fillers(grammar, rng)
        words = before + words + after
        sentence = " ".join(words)
        found.setdefault(sentence, Intent(rule.intent, ordered_slots({**rule.defaults, **slots}), 1.0, sentence))
    return list(found.items())


def sentences_for_corpus(grammar: Grammar, n: int = 100, seed: int = 0,
                         fillers: bool = False) -> list[tuple[str, Intent]]:
    """A balanced sample of ``n`` distinct commands for the benchmark.

    Intents take turns, so jog and move (thousands of sentences) cannot
    crowd out cancel (four); an intent that runs out of sentences drops out.
    """
    rng = random.Random(seed)
    by_intent: dict[str, list[Rule]] = {}
    for rule in grammar.rules:
        by_intent.setdefault(rule.intent, []).append(rule)
    pools: list[list[tuple[str, Intent]]] = []
    for rules in by_intent.values():
        pool: dict[str, Intent] = {}
        for _ in range(10 * n):
            if len(pool) >= n:
                break
            rule = rng.choice(rules)
            words, slots = random_sentence(grammar, rule.tree, rng)
            if fillers:
                before, after = _random_fillers(grammar, rng)
                words = before + words + after
            sentence = " ".join(words)
            pool.setdefault(sentence, Intent(rule.intent, ordered_slots({**rule.defaults, **slots}), 1.0, sentence))
        pools.append(list(pool.items()))
    taken: dict[str, Intent] = {}
    for turn in range(n):
        for pool in pools:
            if turn < len(pool) and len(taken) < n:
                taken.setdefault(*pool[turn])
    return list(taken.items())


def _random_fillers(grammar: Grammar, rng: random.Random) -> tuple[list[str], list[str]]:
    """A filler prefix and a suffix, each in about 15% of samples: fillers are tried, not dominant."""
    before = rng.choice(grammar.prefixes).split() if grammar.prefixes and rng.random() < 0.15 else []
    after = rng.choice(grammar.suffixes).split() if grammar.suffixes and rng.random() < 0.15 else []
    return before, after


def _rule_examples(grammar: Grammar, rule: Rule, rng: random.Random,
                   per_rule: int) -> list[tuple[list[str], dict]]:
    """Every representative sentence of a small template, else ``per_rule`` random ones."""
    if count_representative(grammar, rule.tree) <= per_rule:
        pairs = list(expand(grammar, rule.tree, representative=True))
    else:
        pairs = [random_sentence(grammar, rule.tree, rng) for _ in range(per_rule)]
    return [(words, ordered_slots({**rule.defaults, **slots})) for words, slots in pairs]
