"""``armconsole config``: where the config file is, what it says, and a commented default to start from."""

from __future__ import annotations

import argparse

from console.config import config_path, default_config_text, load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("config", help="show, check or create the config file")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--print-default", action="store_true", help="write a commented default config to stdout")
    group.add_argument("--path", action="store_true", help="print the config file path in use")
    group.add_argument("--check", action="store_true", help="validate the config file (exit 1 when invalid)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.print_default:
        print(default_config_text(), end="")
        return 0
    path = config_path(args.config)
    if args.path:
        print(path)
        return 0
    config = load_config(args.config)  # raises ConfigError with file, key and expectation
    state = "ok" if config.source else "not found: using the built-in defaults"
    print(f"{path}: {state}")
    return 0
