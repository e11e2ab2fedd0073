"""``armconsole sessions``: the recorded session logs (file name, start, length, commands, errors)."""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sessions", help="list the recorded sessions (armconsole replay FILE plays one back)",
        description="List the session logs in $XDG_STATE_HOME/armconsole/sessions (~/.local/state/...), oldest "
                    "first: file name, start (UTC), length, commands understood, errors.")
    parser.add_argument("--json", action="store_true", help="one JSON object per session")
    parser.set_defaults(handler=handle)


def _length(seconds: float) -> str:
    whole = int(round(seconds))
    return f"{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}"


def handle(args: argparse.Namespace) -> int:
    from console.session.store import list_sessions, sessions_dir

    rows = list_sessions()
    if args.json:
        for row in rows:
            print(json.dumps(row.to_json()))
        return 0
    folder = sessions_dir()
    if not rows:
        print(f"no recorded sessions in {folder}")
        return 0
    print(f"sessions in {folder}:")
    print(f"{'file':<34} {'start (UTC)':<20} {'length':>8} {'commands':>8} {'errors':>6}  notes")
    for row in rows:
        notes = row.problem or (f"{row.skipped} unreadable line(s)" if row.skipped else "")
        print(f"{row.name:<34} {row.started:<20} {_length(row.length_s):>8} {row.commands:>8} {row.errors:>6}  "
              f"{notes}".rstrip())
    return 0
