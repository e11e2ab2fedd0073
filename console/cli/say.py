"""``armconsole say "TEXT"``: what the console would understand from a sentence, without audio.

The quickest way to try the grammar, test your own grammar file, or drive the
parser from a script. It prints the intent (or the rejection and its reason)
and exits 0 for an intent, 1 for a rejection, so shell scripts can branch on
it. Nothing is sent to the arm.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from console.intent import Intent


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "say",
        help="parse a sentence into an intent, without audio (exit 0: intent, 1: rejected)",
        description="Parse TEXT with the command grammar and print the intent or the reason it was "
                    "rejected. Exit status: 0 for an intent, 1 for a rejection.",
    )
    parser.add_argument("text", nargs="+", help='the sentence, e.g. "open the gripper" (quotes optional)')
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a readable line")
    parser.add_argument("--grammar", metavar="FILE", action="append", default=[],
                        help="an extra grammar file (repeatable); added to config [voice] grammar_files "
                             "and $XDG_CONFIG_HOME/armconsole/commands.toml")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from console.config import load_config
    from console.voice import grammar as grammar_module
    from console.voice import intents

    config = load_config(getattr(args, "config", None))
    base = config.source.parent if config.source else Path.cwd()
    configured = [base / Path(name).expanduser() for name in config.voice.grammar_files]
    files = grammar_module.user_grammar_files(configured) + [Path(name) for name in args.grammar]
    grammar = grammar_module.load_grammar(files) if files else grammar_module.default_grammar()

    result = intents.parse(" ".join(args.text), grammar)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(describe(result))
    return 0 if isinstance(result, intents.Intent) else 1


def describe(result) -> str:
    """One readable line: ``intent jog: joint=base direction=left degrees=30`` or ``rejected: <reason>``."""
    if isinstance(result, Intent):
        slots = " ".join(f"{key}={value}" for key, value in result.slots.items())
        return f"intent {result.name}" + (f": {slots}" if slots else "")
    return f"rejected: {result.reason}"
