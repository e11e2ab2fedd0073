"""``armconsole config``: where the config file is, what it says, and a commented default to start from.

``--check`` runs every check that ``armconsole run`` would hit (console.config_checks), one line each, so
that an "ok" here means the console will start with this file.
"""

from __future__ import annotations

import argparse

from console import config_checks
from console.config import config_path, default_config_text, load_config
from console.errors import ConfigError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("config", help="show, check or create the config file")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--print-default", action="store_true", help="write a commented default config to stdout")
    group.add_argument("--path", action="store_true", help="print the config file path in use")
    group.add_argument("--check", action="store_true",
                       help="validate the config file and run every check the console would (exit 1 when invalid)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.print_default:
        print(default_config_text(), end="")
        return 0
    try:
        path = config_path(args.config)
    except RuntimeError as err:  # no home directory
        raise ConfigError(f"cannot locate the config file ({err}); set HOME, XDG_CONFIG_HOME or pass "
                          f"--config PATH") from None
    if args.path:
        print(path)
        return 0
    config = load_config(args.config, checks=None)  # the file's own mistakes: ConfigError with file and key
    print("ok    values: known sections and keys, of the right types, finite and in range")
    results = config_checks.run_checks(config, "check")
    for result in results:
        print("\n".join(result.lines()))
    problems = config_checks.problems_of(results)
    if problems:
        raise config_checks.summary_error(path, problems, "listed above")
    state = "ok" if config.source else "not found: using the built-in defaults"
    print(f"{path}: {state}")
    return 0
