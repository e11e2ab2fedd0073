"""``armconsole doctor [--port PORT] [--json]``: check everything a run needs and say what to fix.

One line per check (``ok``, ``info``, ``FAIL``, ``skip``), each failure followed by one ``fix:`` line; exit 0
only when nothing failed. ``--json`` prints one JSON list of ``{check, ok, detail, fix, status}`` instead.
The checks live in ``console.doctor`` (no Textual), imported when the command runs: ``armconsole --help``
must not load pyserial or PortAudio.
"""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "doctor",
        help="check the port, the board, the microphone, the recognizer and the files, and say what to fix",
        description="Check, in order: the serial port, the board (VER at the configured baud, else at 115200, "
                    "38400 and 9600), its protocol and firmware version, PortAudio and the microphone, the "
                    "recognizer and voice profile, the config and the pose file. Nothing moves the arm. "
                    "Exit 0 only when everything a run needs is fine.")
    parser.add_argument("--port", metavar="PORT", help="serial port or pyserial URL (default: [link] port)")
    parser.add_argument("--json", action="store_true",
                        help="one JSON list on stdout: [{check, ok, detail, fix, status}, ...]")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from console.doctor import DoctorOptions, all_ok, run_doctor

    options = DoctorOptions(config=getattr(args, "config", None), port=args.port)
    if args.json:
        findings = run_doctor(options)
        print(json.dumps([f.to_json() for f in findings]))
        return 0 if all_ok(findings) else 1

    def show(finding) -> None:
        print("\n".join(finding.lines()), flush=True)

    findings = run_doctor(options, on_finding=show)
    failures = [f for f in findings if f.status == "fail"]
    if failures:
        print(f"{len(failures)} problem{'s' if len(failures) > 1 else ''}: fix the first one first, then run "
              "`armconsole doctor` again")
        return 1
    print("everything the console needs is fine")
    return 0
