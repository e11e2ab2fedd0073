"""``armconsole train``: enrollment, training the recognizer on one speaker's voice.

``armconsole train prompts [--count N] [--json]`` prints the sentences to read (``console.voice.
enrollment_prompts``): record each one as ``DIR/<id>.wav``. Building a profile from those recordings
(``train NAME --from DIR``) is the next step of issue 12 and is not here yet.
"""

from __future__ import annotations

import argparse
import json

from console.errors import UserError

PROMPTS = "prompts"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train the recognizer on your voice: the sentences to read (train prompts)",
        description="`train prompts` prints the sentences to record for enrollment, one per line with its id "
                    "(record each as <id>.wav).")
    parser.add_argument("name", metavar="prompts", help="`prompts`: print the sentences to read")
    parser.add_argument("--count", type=int, default=None, metavar="N",
                        help="how many prompts (default 30: every command word, number word and unit once)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.set_defaults(handler=run_train)


def run_train(args: argparse.Namespace) -> int:
    if args.name == PROMPTS:
        return _print_prompts(args)
    raise UserError(f"unknown train command {args.name!r}: only `armconsole train prompts` exists so far")


def _print_prompts(args: argparse.Namespace) -> int:
    from pathlib import Path

    from console.config import load_config
    from console.voice import grammar as grammar_module
    from console.voice.enrollment_prompts import DEFAULT_COUNT, choose_prompts

    count = DEFAULT_COUNT if args.count is None else args.count
    if count < 1:
        raise UserError(f"--count must be at least 1 (got {count})")
    voice = load_config(args.config).voice
    grammar = grammar_module.load_grammar([Path(p) for p in voice.grammar_files])
    prompts = choose_prompts(grammar, count)
    if args.json:
        print(json.dumps({"prompts": [p.to_json() for p in prompts]}, ensure_ascii=False))
    else:
        for prompt in prompts:
            print(f"{prompt.id}  {prompt.text}")
    return 0
