"""``armconsole ports``: which serial ports this machine has, so the user can pick the arm's.

Lists pyserial's ``list_ports`` (device, description, USB ids). A USB-serial adapter that is missing here is
a driver or cable problem, not a console one; a port listed here that the console cannot open is usually a
permission problem (the ``dialout`` group), which ``armconsole run`` explains when it happens.
"""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ports",
        help="list the serial ports (to find the arm's)",
        description="List the serial ports pyserial can see, with their descriptions and USB ids.",
    )
    parser.add_argument("--json", action="store_true", help='one JSON object on stdout: {"ports": [...]}')
    parser.add_argument("--all", action="store_true", help="include ports without a description (e.g. ttyS*)")
    parser.set_defaults(handler=run_ports)


def list_ports(include_all: bool = False) -> list[dict[str, str | None]]:
    """Serial ports as plain dicts, most useful first (USB adapters before built-in UARTs)."""
    from serial.tools import list_ports as lp

    found = []
    for info in lp.comports(include_links=False):
        described = info.description and info.description != "n/a"
        if not include_all and not described and info.vid is None:
            continue
        found.append(
            {
                "device": info.device,
                "description": info.description if described else None,
                "hwid": info.hwid if info.hwid != "n/a" else None,
                "manufacturer": info.manufacturer,
                "serial_number": info.serial_number,
            }
        )
    found.sort(key=lambda p: (p["hwid"] is None or "USB" not in (p["hwid"] or ""), p["device"]))
    return found


def run_ports(args: argparse.Namespace) -> int:
    ports = list_ports(include_all=args.all)
    if args.json:
        print(json.dumps({"ports": ports}))
        return 0
    if not ports:
        print("no serial ports found.")
        print("Plug in the arm's USB-serial adapter (then check `dmesg` for its name), try --all for built-in")
        print("UARTs, or run the console with --sim to use the simulated arm.")
        return 0
    width = max(len(p["device"] or "") for p in ports)
    for p in ports:
        extra = f"  [{p['hwid']}]" if p["hwid"] else ""
        print(f"{p['device']:<{width}}  {p['description'] or '-'}{extra}")
    return 0
