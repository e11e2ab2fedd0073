"""``armconsole sim``: run the simulated arm on a pty for another program (or another console) to use.

Prints the pty path alone on the first stdout line (so ``PORT=$(armconsole sim | head -1)`` works), then
runs until interrupted. ``--link PATH`` adds a stable symlink, so a console configured with that path keeps
working across restarts of the simulator (it reconnects by itself).
"""

from __future__ import annotations

import argparse
import signal
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sim",
        help="run the simulated arm (the real firmware core) on a pty",
        description="Start firmware/build/armsim on a pseudo-terminal, print its path, run until Ctrl-C.",
    )
    parser.add_argument("--baud", type=int, default=None, help="pace the simulated wire at this baud rate "
                                                              "(default 115200; 0 = unpaced)")
    parser.add_argument("--link", metavar="PATH", default=None, help="also make PATH a symlink to the pty")
    parser.add_argument("--debug", action="store_true",
                        help="print 'frame=<n> pulses=...' on stderr whenever an output changes")
    parser.set_defaults(handler=run_sim)


def run_sim(args: argparse.Namespace) -> int:
    from console.link.virtual import start_sim

    # --debug: armsim writes its frame lines straight to our stderr (nothing buffered here).
    sim = start_sim(link_path=args.link, baud=args.baud, debug=args.debug, capture_debug=False)
    print(sim.path, flush=True)
    if args.link:
        print(f"pty {sim.pty_path} (linked as {args.link})", file=sys.stderr, flush=True)

    def terminate(signum, frame):  # noqa: ARG001 - signal handler signature
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    try:
        while sim.running:
            sim.process.wait()
        print("armconsole: the simulated arm exited", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        sim.stop()

