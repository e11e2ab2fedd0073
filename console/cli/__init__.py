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
from collections.abc import Sequence

from console import __version__
from console.errors import UserError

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
    "config_cmd",
)

DEFAULT_SUBCOMMAND = "run"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="armconsole",
        description="Voice-controlled console for the Lynxmotion Lynx 6 robot arm.",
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


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(args_list)
    if getattr(args, "handler", None) is None:
        commands = parser._subparsers._group_actions[0].choices if parser._subparsers else {}
        if DEFAULT_SUBCOMMAND in commands:
            args = parser.parse_args([*args_list, DEFAULT_SUBCOMMAND])
        else:
            parser.print_help()
            return 0
    try:
        return int(args.handler(args) or 0)
    except UserError as err:
        print(f"armconsole: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        return 130
