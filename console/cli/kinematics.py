"""``armconsole ik`` and ``armconsole fk``: the arm core from the shell, for people and for scripts.

``--json`` prints one object on stdout with the keys other tools rely on: ``joints`` and ``pulses_us`` (by
joint name), ``tip`` (x, y, z, pitch), and ``error`` when a target is rejected (exit status 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from console.arm import kinematics, servo
from console.arm.safety import check_joints
from console.arm.model import JOINTS, ArmModel
from console.config import load_config

EXIT_REJECTED = 2


def register(subparsers: argparse._SubParsersAction) -> None:
    ik = subparsers.add_parser("ik", help="joint angles and pulses for a fingertip target",
                               description="Inverse kinematics: fingertip x, y, z (mm) with gripper pitch and "
                                           "roll (deg) -> joint angles and servo pulses.")
    ik.add_argument("x", type=float, help="mm, forward from the base axis")
    ik.add_argument("y", type=float, help="mm, to the left")
    ik.add_argument("z", type=float, help="mm, above the table")
    ik.add_argument("--pitch", type=float, default=0.0, help="gripper angle above horizontal (deg; -90 = down)")
    ik.add_argument("--roll", type=float, default=0.0, help="wrist rotation (deg)")
    ik.add_argument("--gripper", type=float, default=None, help="gripper angle (deg; default: home)")
    ik.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ik.set_defaults(handler=run_ik)

    fk = subparsers.add_parser("fk", help="fingertip position for joint angles",
                               description="Forward kinematics: joint angles (deg) -> fingertip x, y, z, pitch.")
    for name in JOINTS[:4]:
        fk.add_argument(name, type=float, help="deg")
    fk.add_argument("roll", type=float, help="wrist rotation (deg)")
    fk.add_argument("--gripper", type=float, default=None, help="gripper angle (deg; default: home)")
    fk.add_argument("--json", action="store_true", help="one JSON object on stdout")
    fk.set_defaults(handler=run_fk)


def _model(args: argparse.Namespace) -> ArmModel:
    return load_config(args.config).arm_model()


def _report(model: ArmModel, joints: list[float]) -> dict[str, Any]:
    tip = kinematics.forward(model, joints)
    pulses = servo.pulses_by_joint(model, servo.joints_to_pulses(model, joints))
    return {
        "joints": {name: round(angle, 6) for name, angle in zip(JOINTS, joints)},
        "pulses_us": pulses,
        "tip": {"x": round(tip.x, 6), "y": round(tip.y, 6), "z": round(tip.z, 6), "pitch": round(tip.pitch, 6)},
    }


def _print_table(report: dict[str, Any]) -> None:
    print(f"{'joint':<13}{'angle':>9}  {'pulse':>6}")
    for name in JOINTS:
        print(f"{name:<13}{report['joints'][name]:>8.2f}°  {report['pulses_us'][name]:>4} us")
    t = report["tip"]
    print(f"fingertip x {t['x']:.1f} mm  y {t['y']:.1f} mm  z {t['z']:.1f} mm  pitch {t['pitch']:.1f}°")


def run_ik(args: argparse.Namespace) -> int:
    model = _model(args)
    try:
        arm = kinematics.inverse(model, args.x, args.y, args.z, pitch=args.pitch, roll=args.roll)
    except kinematics.Rejected as err:
        if args.json:
            print(json.dumps({"error": err.message, "code": err.code}))
        print(f"armconsole: target rejected: {err.message}", file=sys.stderr)
        return EXIT_REJECTED
    gripper = model.joint("gripper").home_deg if args.gripper is None else args.gripper
    report = _report(model, [*map(float, arm), gripper])
    if args.json:
        print(json.dumps(report))
    else:
        _print_table(report)
    return 0


def run_fk(args: argparse.Namespace) -> int:
    model = _model(args)
    gripper = model.joint("gripper").home_deg if args.gripper is None else args.gripper
    joints = [args.base, args.shoulder, args.elbow, args.wrist, args.roll, gripper]
    report = _report(model, joints)
    problems = check_joints(model, joints)
    if problems:
        report["warnings"] = problems
    if args.json:
        print(json.dumps(report))
    else:
        _print_table(report)
        for problem in problems:
            print(f"warning: {problem}", file=sys.stderr)
    return 0
