"""``armconsole run``: the console. The Textual TUI by default, or ``--headless`` for JSON events.

``armconsole`` with no subcommand runs this with no options: the TUI on the simulated arm when no port is
configured (the no-hardware default), so a newcomer's ``make run`` shows the whole chain working.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from console.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="the console: the TUI, or --headless JSON events for scripts, tests and benchmarks",
        description="Run the arm console. Without --port (and without [link] port in the config) the "
        "simulated arm (firmware/build/armsim) is started and used.",
    )
    parser.add_argument("--headless", action="store_true", help="no TUI: print events as JSON, one per line")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="use the simulated arm even if a port is configured")
    where.add_argument("--port", metavar="PORT", help="serial port or pyserial URL of a real board")
    where.add_argument("--sim-port", metavar="PTY",
                       help="a simulated arm another process runs (armconsole sim, armconsole serve --sim): "
                            "use it as the simulated arm instead of starting one")
    parser.add_argument("--wav", nargs="+", default=[], metavar="FILE", type=Path,
                        help="WAV files to play through the recognizer, in order (headless)")
    parser.add_argument("--script", metavar="FILE", type=Path,
                        help="commands, one per line as spoken, each after the previous motion (headless)")
    parser.add_argument("--listen", choices=("on", "off", "push_to_talk"),
                        help="listening at start (default: the config's [voice] listen; headless: off)")
    parser.add_argument("--profile", metavar="NAME",
                        help="voice profile to use (armconsole train; default: the config's [voice] profile)")
    parser.add_argument("--yes", action="store_true",
                        help="headless: answer every confirmation yes (each is logged); without it a question "
                             "fails its line unless the next line is yes or cancel")
    parser.add_argument("--keep-going", action="store_true",
                        help="headless: go on after a refused line or file (the exit status still says so)")
    parser.add_argument("--no-frames", action="store_true",
                        help="headless: do not print the 50 Hz frame events")
    parser.add_argument("--no-demo", action="store_true",
                        help="TUI: never play the bundled sample commands by themselves (they play on the "
                             "simulated arm when no microphone listens)")
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from console.config import load_config

    config = load_config(getattr(args, "config", None), checks="run")  # what `config --check` checks too
    if getattr(args, "profile", None) is not None:
        from console.voice.profiles import check_name

        config.voice.profile = check_name(args.profile) if args.profile else ""
    if config.voice.profile and config.voice.backend == "vosk":
        raise UserError(f"voice profile {config.voice.profile!r} cannot be used with vosk: profiles adapt "
                        "pocketsphinx's acoustic model only; drop --profile (or [voice] profile)")
    sim = True if args.sim else (False if args.port or args.sim_port else None)
    sim_port = args.sim_port or None
    if not args.headless:
        if args.script or args.wav:
            raise UserError("--script and --wav need --headless (the TUI plays demo recordings itself)")
        return _run_tui(config, port=args.port, sim=sim, listen=args.listen, sim_port=sim_port,
                        demo=False if args.no_demo else "auto")
    import asyncio

    from console.headless import run_headless

    skip = frozenset({"frame"}) if args.no_frames else frozenset()
    return asyncio.run(
        run_headless(
            config,
            port=args.port,
            sim=sim,
            sim_port=sim_port,
            wav_files=tuple(args.wav),
            script=args.script,
            listen=args.listen or "off",
            keep_going=args.keep_going,
            yes=args.yes,
            skip_types=skip,
        )
    )


def _run_tui(config: object, *, port: str | None, sim: bool | None, listen: str | None,
             sim_port: str | None = None, demo: bool | str = "auto") -> int:
    """The TUI owns the loop (Textual's); the app starts the engine on mount and stops it on exit/SIGHUP
    (or, in a browser through ``armconsole serve``, when the tab closes: textual-serve asks it to quit)."""
    try:
        from console.tui.app import ArmConsoleApp
    except ImportError as err:
        raise UserError(f"the TUI is not available ({err}); use `armconsole run --headless`") from None
    from console.engine import Engine

    engine = Engine(config, port=port, sim=sim, listen=listen, sim_port=sim_port)
    app = ArmConsoleApp(engine, config=config, demo=demo)
    app.run()
    return int(app.return_code or 0)
