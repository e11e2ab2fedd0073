"""The ``armconsole`` command line.

One argparse parser; each subcommand lives in its own module in this package
and exposes ``register(subparsers)``, which adds its parser and sets
``handler=<function(args) -> int>``. Keeping them apart lets the kinematics,
link, voice and console layers grow their commands without touching each
other, and importing a subcommand module is cheap: heavy imports (textual,
vosk, sounddevice) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Collection, Sequence

from console import __version__
from console.errors import UserError, one_line

# Order is the order of ``armconsole --help``.
SUBCOMMAND_MODULES = (
    "run",
    "kinematics",
    "listen",
    "say",
    "models",
    "train",
    "ports",
    "sim",
    "serve",
    "calibrate",
    "config_cmd",
    "sessions",
    "replay",
    "doctor",
)

DEFAULT_SUBCOMMAND = "run"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="armconsole",
        description="Voice-controlled console for the Lynxmotion Lynx 6 robot arm.",
        epilog="Without a COMMAND the console itself runs: `armconsole [--sim | --port PORT] [...]` is "
               "`armconsole run [--sim | --port PORT] [...]`, with every option of run (armconsole run --help).",
    )
    parser.add_argument("--version", action="version", version=f"armconsole {__version__}")
    parser.add_argument(
        "--config",
        metavar="PATH",
        help="config file (default: $ARMCONSOLE_CONFIG, else $XDG_CONFIG_HOME/armconsole/config.toml)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        module_name = f"{__name__}.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue  # a layer that has not been built yet
        importlib.import_module(module_name).register(subparsers)
    return parser


#: The top-level options and whether each takes a value (they stay in front of an inserted subcommand).
GLOBAL_OPTIONS = {"--config": True}


def with_default_command(args: Sequence[str], commands: Collection[str]) -> list[str]:
    """``args`` with ``run`` inserted when no subcommand is named: ``armconsole --sim`` is ``armconsole run
    --sim`` (README: ``armconsole`` alone is the console, so the console's own options work without
    ``run``). The top-level options (``--config PATH``) stay in front, wherever they were written."""
    front: list[str] = []
    rest: list[str] = []
    i = 0
    while i < len(args):
        arg = args[i]
        name = arg.split("=", 1)[0]
        if arg in commands and not rest:
            return list(args)  # a subcommand is named: argparse takes it from here
        if name in ("-h", "--help", "--version"):
            if not rest:
                return list(args)  # before any console option: the top-level parser's help and version
        elif name in GLOBAL_OPTIONS:
            takes_value = GLOBAL_OPTIONS[name] and "=" not in arg
            front += args[i:i + 2] if takes_value else [arg]
            i += 2 if takes_value else 1
            continue
        rest.append(arg)
        i += 1
    return [*front, DEFAULT_SUBCOMMAND, *rest]


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices if parser._subparsers else {}
    if DEFAULT_SUBCOMMAND in commands:
        args_list = with_default_command(args_list, commands)
    args = parser.parse_args(args_list)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.handler(args) or 0)
    except UserError as err:
        print(f"armconsole: error: {one_line(str(err))}", file=sys.stderr)  # what the user wrote may hold a newline
        return err.exit_code
    except KeyboardInterrupt:
        return 130
