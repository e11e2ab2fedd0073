"""The one command grammar: ``commands.toml`` (plus the user's files) -> matcher, JSGF, vosk phrases.

Every spoken command the console understands is written once, as sentence
templates in a TOML data file, and everything that needs to know the commands
is generated from it: the text matcher behind ``intents.parse``, the JSGF
grammar pocketsphinx decodes against, the vosk phrase list, the recognizer
vocabulary, and example sentences (with the intent each must produce) for
tests and the voice benchmark. Keeping one source means a command added for
the matcher can never be missing from the recognizers, or the reverse.

The package, one idea a module (this file only re-exports the public names):

    slots       the slot contract: canonical intents, their slots and values
    words       the words a grammar is written in; text normalization
    templates   the template syntax, parsed to a tree
    lists       slot lists: value tables and spoken number ranges
    model       ``Grammar`` and ``Rule``: the loaded data, with its operations as methods
    matcher     words -> intent (one regex per template, first match wins)
    sentences   counting, spelling out and drawing the sentences behind the templates
    sampling    example sentences with their intents (tests, benchmark corpora)
    emitters    JSGF, vosk phrases and the vocabulary for the recognizers
    builder     TOML documents -> a validated, compiled ``Grammar``
    checks      the checks that need the merged grammar
    loading     the built-in file, the user's files, the per-process default grammar

PURE: standard library, ``numbers`` and ``console.intent`` only.
"""

from console.voice.grammar.lists import SlotList
from console.voice.grammar.loading import BUILTIN_FILE, default_grammar, load_grammar, user_grammar_files
from console.voice.grammar.model import Grammar, Rule
from console.voice.grammar.slots import (
    CANONICAL_SLOTS,
    CLOSED_VALUES,
    JOG_DIRECTIONS,
    JOINTS,
    NUMERIC_SLOTS,
    SLOT_ORDER,
    TEXT_SLOTS,
    canonical_problem,
    ordered_slots,
)
from console.voice.grammar.templates import (
    Alt,
    ListRef,
    Node,
    Opt,
    RuleRef,
    Seq,
    TemplateError,
    Word,
    parse_template,
    walk,
)
from console.voice.grammar.words import NUMBER_LIMIT, is_word, name_values, normalize_text

__all__ = [
    "BUILTIN_FILE", "CANONICAL_SLOTS", "CLOSED_VALUES", "JOG_DIRECTIONS", "JOINTS", "NUMBER_LIMIT", "NUMERIC_SLOTS",
    "SLOT_ORDER", "TEXT_SLOTS", "Alt", "Grammar", "ListRef", "Node", "Opt", "Rule", "RuleRef", "Seq", "SlotList",
    "TemplateError", "Word", "canonical_problem", "default_grammar", "is_word", "load_grammar", "name_values",
    "normalize_text", "ordered_slots", "parse_template", "user_grammar_files", "walk",
]
