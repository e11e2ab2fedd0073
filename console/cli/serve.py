"""``armconsole serve``: the console in a browser (textual-serve), one console process per tab.

Loopback by default; any other address needs the access token (printed once with the URL, or fixed with
``--token-file``). See console/web/ and docs/web.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from console.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="serve the console to a web browser (textual-serve); one arm, one owner",
        description="Serve the real console (the TUI) to web browsers: each tab runs `armconsole run`. "
        "Loopback (127.0.0.1) by default; any other --host needs an access token, printed once with the URL. "
        "Anyone with the URL controls the arm: on a network, put a reverse proxy with TLS in front.",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8765, help="TCP port to listen on (default 8765)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true",
                       help="one simulated arm, started here and shared by the tabs (one owner at a time)")
    where.add_argument("--port-serial", metavar="PORT", help="serial port or pyserial URL of a real board")
    parser.add_argument("--profile", metavar="NAME", help="voice profile for the consoles (armconsole train)")
    parser.add_argument("--token-file", metavar="FILE", type=Path,
                        help="a fixed access token, read from FILE (default: a new one at every start)")
    parser.add_argument("--public-url", metavar="URL",
                        help="the base URL browsers use, e.g. behind a reverse proxy (default http://HOST:PORT)")
    parser.add_argument("--no-demo", action="store_true",
                        help="the consoles never play the bundled sample commands by themselves")
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from console.config import load_config
    from console.web.access import needs_token, new_token, read_token_file

    if not 0 < args.port < 65536:
        raise UserError(f"--port must be a TCP port (1-65535), not {args.port}")
    config = load_config(getattr(args, "config", None), checks="run")  # a broken config fails here, once
    if args.profile:
        from console.voice.profiles import check_name

        check_name(args.profile)
    try:
        from console.web.server import ServeOptions, serve
    except ImportError as err:
        raise UserError(f"serving to a browser needs textual-serve ({err}): pip install textual-serve") from None
    token = None
    if args.token_file is not None:
        token = read_token_file(args.token_file)
    elif needs_token(args.host):
        token = new_token()
    # Neither --sim nor --port-serial: the config's port, else (like `armconsole run`) the simulated arm.
    sim = args.sim or (not args.port_serial and not config.link.port)
    options = ServeOptions(
        host=args.host, port=args.port, token=token, sim=sim, sim_baud=config.link.baud,
        serial_port=args.port_serial, profile=args.profile, config=getattr(args, "config", None),
        demo=not args.no_demo, public_url=args.public_url,
    )
    return serve(options)
