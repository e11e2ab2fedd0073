"""``armconsole train``: enrollment, training the recognizer on one speaker's voice.

- ``train prompts [--count N] [--json]``: the sentences to read (``console.voice.enrollment_prompts``);
  record each one as ``DIR/<id>.wav``.
- ``train NAME --from DIR [--add] [--count N] [--json]``: check every recording, adapt pocketsphinx's model
  to the usable ones and install the profile NAME (``console.voice.enrollment``). Exit 0 when a profile was
  written, 1 when too few recordings were usable (nothing is written then).
- ``train NAME [--count N] [--device D] [--timeout S] [--restart]``: record the prompts from the microphone,
  one by one, and build the profile (console/cli/train_mic.py); resumable.
- ``train --list``, ``train --delete NAME [--yes]``.

Use a profile with ``--profile NAME`` on ``listen`` and ``run``, or ``[voice] profile`` in the config.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from console.errors import UserError

PROMPTS = "prompts"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train the recognizer on your voice (train prompts; train NAME --from DIR)",
        description="`train prompts` prints the sentences to record (one <id>.wav each); `train NAME --from "
                    "DIR` checks the recordings and builds the voice profile NAME from the usable ones.")
    parser.add_argument("name", nargs="?", metavar="NAME",
                        help="`prompts` to print the sentences, else the profile to build")
    parser.add_argument("--from", dest="from_dir", metavar="DIR", type=Path,
                        help="the recordings: DIR/<id>.wav for each prompt id")
    parser.add_argument("--add", action="store_true", help="extend the profile NAME with new recordings")
    parser.add_argument("--count", type=int, default=None, metavar="N",
                        help="how many prompts (default 31: every command word, number word and unit once); "
                             "build with the count you recorded")
    parser.add_argument("--device", metavar="DEVICE", default=None,
                        help="microphone (index or part of its name) for `train NAME`; default: [voice] device")
    parser.add_argument("--timeout", type=float, default=None, metavar="S",
                        help="seconds a take waits for speech before it counts as silent (default 8)")
    parser.add_argument("--restart", action="store_true",
                        help="`train NAME`: discard the takes of an interrupted session and start over")
    parser.add_argument("--list", action="store_true", help="list the voice profiles")
    parser.add_argument("--delete", metavar="NAME", help="delete a voice profile")
    parser.add_argument("--yes", action="store_true", help="do not ask before deleting")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.set_defaults(handler=run_train)


def run_train(args: argparse.Namespace) -> int:
    if args.list:
        return _list(args)
    if args.delete:
        return _delete(args)
    if args.name == PROMPTS:
        return _print_prompts(args)
    if not args.name:
        raise UserError("say what to do: `armconsole train NAME` (record from the microphone), `train prompts`, "
                        "`train NAME --from DIR`, `train --list` or `train --delete NAME`")
    if args.from_dir is None:
        return _record(args)
    return _build(args)


def _record(args: argparse.Namespace) -> int:
    from console.cli import train_mic
    from console.voice import enrollment, enrollment_session, profiles
    from console.voice.recognizers import sphinx_adaptation

    profiles.check_name(args.name)
    if args.timeout is None:
        args.timeout = enrollment_session.NO_SPEECH_S
    train_mic.check_interactive_args(args)
    sphinx_adaptation.tool_paths(enrollment.DEFAULT_METHODS)  # say what to install before anyone reads 30 prompts
    if args.add and not profiles.profile_dir(args.name).is_dir():
        raise UserError(f"--add: there is no voice profile {args.name!r} to extend (leave --add out to create it)")
    return train_mic.record(args, _grammar(args))


def _grammar(args: argparse.Namespace) -> Any:
    from console.config import load_config
    from console.voice import grammar as grammar_module

    voice = load_config(args.config).voice
    return grammar_module.load_grammar([Path(p) for p in voice.grammar_files])


def _prompts(args: argparse.Namespace, grammar: Any) -> list[Any]:
    from console.voice.enrollment_prompts import DEFAULT_COUNT, choose_prompts

    count = DEFAULT_COUNT if args.count is None else args.count
    if count < 1:
        raise UserError(f"--count must be at least 1 (got {count})")
    return choose_prompts(grammar, count)


def _print_prompts(args: argparse.Namespace) -> int:
    prompts = _prompts(args, _grammar(args))
    if args.json:
        print(json.dumps({"prompts": [p.to_json() for p in prompts]}, ensure_ascii=False))
    else:
        for prompt in prompts:
            print(f"{prompt.id}  {prompt.text}")
    return 0


def _build(args: argparse.Namespace) -> int:
    from console.voice import enrollment, profiles

    profiles.check_name(args.name)
    if not args.from_dir.is_dir():
        raise UserError(f"{args.from_dir}: no such directory")
    if args.add and not profiles.profile_dir(args.name).is_dir():
        raise UserError(f"--add: there is no voice profile {args.name!r} to extend (leave --add out to create it)")
    if not args.add and profiles.profile_dir(args.name).is_dir() and not args.json:
        print(f"profile {args.name!r} exists: it is replaced once the new one is built", file=sys.stderr)
    grammar = _grammar(args)
    prompts = _prompts(args, grammar)

    def progress(take: enrollment.Take) -> None:
        if not args.json:
            print(f"{take.id}  {'ok' if take.reason is None else 'rejected: ' + take.reason}  ({take.text})",
                  file=sys.stderr)

    try:
        report = enrollment.build_profile(args.name, args.from_dir, prompts, grammar, add=args.add,
                                          progress=progress)
    except enrollment.TooFewRecordings as err:
        if args.json:
            print(json.dumps({"profile": args.name, "error": str(err).split("\n")[0]}))
        raise UserError(str(err)) from None
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        print(f"voice profile {report.profile!r}: {report.used} recording(s) used, {len(report.rejected)} "
              f"rejected, built in {report.seconds:.1f} s -> {report.path}")
        print(f"use it with `armconsole run --profile {report.profile}` or [voice] profile = \"{report.profile}\"")
    return 0


def _list(args: argparse.Namespace) -> int:
    from console.voice import profiles

    found = profiles.list_profiles()
    if args.json:
        print(json.dumps({"profiles": found, "dir": str(profiles.voices_dir())}))
        return 0
    if not found:
        print(f"no voice profiles in {profiles.voices_dir()} (make one: `armconsole train prompts`)")
    for entry in found:
        print(_describe(entry))
    return 0


def _describe(entry: dict[str, Any]) -> str:
    if "problem" in entry:
        return f"  {entry['name']:16} UNUSABLE: {entry['problem']}"
    return (f"  {entry['name']:16} {entry['recordings']} recordings, {'+'.join(entry['adaptation'])}, "
            f"updated {entry['updated']}  {entry['path']}")


def _delete(args: argparse.Namespace) -> int:
    from console.voice import profiles

    path = profiles.profile_dir(args.delete)
    if not path.is_dir():
        raise UserError(f"{path}: no such voice profile")
    if not args.yes:
        if not sys.stdin.isatty():
            raise UserError(f"deleting {path} needs confirmation: run it in a terminal or add --yes")
        answer = input(f"delete voice profile {args.delete!r} ({path}) and its recordings? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            print("kept")
            return 1
    profiles.delete(args.delete)
    print(json.dumps({"deleted": str(path)}) if args.json else f"deleted {path}")
    return 0
