"""``armconsole replay FILE``: a recorded session in the TUI, read-only, or its events as JSON (``--json``).

Nothing here opens a port or starts the simulated arm: the TUI is given a ReplayEngine
(console.session.replay), whose every motion and link call refuses.
"""

from __future__ import annotations

import argparse
import json
import sys

from console.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay", help="play a recorded session back: the TUI read-only, or --json events",
        description="Play back a session log (a path, or a file name from `armconsole sessions`). The TUI "
                    "opens read-only: no port is opened and nothing moves; space pauses, . steps one event, "
                    "< and > seek 10 s, x and X change the speed.")
    parser.add_argument("file", metavar="FILE", help="the session log")
    parser.add_argument("--json", action="store_true", help="print the recorded events as JSON lines, no TUI")
    parser.add_argument("--type", metavar="TYPES", default="",
                        help="with --json: only these event types, comma-separated (e.g. intent,rejected)")
    parser.add_argument("--speed", type=float, default=1.0, metavar="X", help="playback speed (default 1)")
    parser.add_argument("--from", dest="start", type=float, default=0.0, metavar="SECONDS",
                        help="start this many seconds into the session")
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from console.session import store

    if not args.speed > 0:
        raise UserError(f"--speed must be above 0, not {args.speed:g}")
    if args.start < 0:
        raise UserError(f"--from must be 0 or more seconds, not {args.start:g}")
    path = store.resolve(args.file)
    contents = store.load(path)
    if args.json:
        return _print_json(contents, args.type)
    if args.type:
        raise UserError("--type filters the --json output; add --json")
    return _run_tui(args, path, contents)


def _print_json(contents: object, types: str) -> int:
    wanted = {t.strip() for t in types.split(",") if t.strip()}
    lines = [contents.header, *contents.events]  # type: ignore[attr-defined]
    try:
        for event in lines:
            if not wanted or event.get("type") in wanted:
                sys.stdout.write(json.dumps(event) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        pass
    skipped = contents.skipped  # type: ignore[attr-defined]
    if skipped:
        shown = ", ".join(map(str, skipped[:10])) + (", ..." if len(skipped) > 10 else "")
        print(f"armconsole: skipped {len(skipped)} unreadable line(s) (line {shown})", file=sys.stderr)
    return 0


def _run_tui(args: argparse.Namespace, path: object, contents: object) -> int:
    from console.config import load_config

    config = load_config(getattr(args, "config", None))
    try:
        from console.tui.app import ArmConsoleApp
    except ImportError as err:
        raise UserError(f"the TUI is not available ({err}); use `armconsole replay FILE --json`") from None
    from console.session.replay import ReplayEngine

    engine = ReplayEngine(config, contents, path.name, speed=args.speed, start_s=args.start)  # type: ignore[attr-defined]
    app = ArmConsoleApp(engine, config=config, demo=False)
    app.run()
    return int(app.return_code or 0)
