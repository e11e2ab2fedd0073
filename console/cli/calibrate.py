"""``armconsole calibrate``: the guided servo calibration (the TUI on its calibration screen), or
``--print`` the calibration in use with its limits in degrees and in microseconds.

See docs/calibration.md for the steps. ``--print`` reads only the config file: no arm is needed.
"""

from __future__ import annotations

import argparse

from console.errors import UserError

JOINT_NAMES = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="guided servo calibration (TUI), or --print the calibration in use",
        description="Open the console on its calibration screen: joint by joint, two reference positions, "
        "both end stops and a test sweep; saving writes [servo.*] and [joints.*] into the config file "
        "(after a backup). --print shows the calibration in use instead.",
    )
    parser.add_argument("--joint", choices=JOINT_NAMES, help="only this joint (default: all)")
    parser.add_argument("--print", dest="print_only", action="store_true",
                        help="print the calibration in use (limits in degrees and us) and exit")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="calibrate the simulated arm")
    where.add_argument("--port", metavar="PORT", help="serial port or pyserial URL of a real board")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from console.arm.calibration import describe
    from console.config import load_config

    config = load_config(getattr(args, "config", None))
    model = config.arm_model()
    if args.print_only:
        source = config.source or "built-in defaults (no config file)"
        print(f"calibration from {source}")
        for name in [args.joint] if args.joint else JOINT_NAMES:
            print("\n".join(describe(model.joint(name))))
        return 0
    try:
        from console.tui.app import ArmConsoleApp
    except ImportError as err:
        raise UserError(f"the TUI is not available ({err}); `armconsole calibrate --print` still works") from None
    from console.engine import Engine

    sim = True if args.sim else (False if args.port else None)
    engine = Engine(config, port=args.port, sim=sim, listen="off")
    app = ArmConsoleApp(engine, config=config, demo=False)
    app.start_calibration = [args.joint] if args.joint else []
    app.run()
    return int(app.return_code or 0)
