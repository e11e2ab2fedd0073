"""Actions benchmark: how long planning takes, and how faithfully a plan reaches the servos.

Prints, from one run:

* planning time per action (median of repeated runs): the pure planner + motion + IK + every-sample checks;
* for a few actions streamed to the real simulated arm (firmware/build/armsim on a pty, via ArmLink at
  115200 baud): setpoint interval p50 / p99 / max deviation from the 20 ms frame, schedule shifts, and the
  worst servo-frame speed as a fraction of the speed limit, per frame and over 10 frames (from armsim's
  --debug trace), with the plan's own worst (what the executor handed over) for comparison.

    python benchmarks/actions_benchmark.py [--repeat 20] [--no-sim]
"""

from __future__ import annotations

import argparse
import asyncio
import re
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from console.arm import actions, motion, servo  # noqa: E402
from console.arm.model import ArmModel  # noqa: E402

MODEL = ArmModel.lynx6()
LIMITS = motion.MotionLimits()
HOME = np.array(MODEL.home)

BUILDERS = {
    "home from park": lambda: actions.home(MODEL, LIMITS, np.array(MODEL.park)),
    "turn 40": lambda: actions.turn(MODEL, LIMITS, HOME, "left", 40),
    "nod": lambda: actions.nod(MODEL, LIMITS, HOME),
    "wave": lambda: actions.wave(MODEL, LIMITS, HOME),
    "dance": lambda: actions.dance(MODEL, LIMITS, HOME),
    "pick": lambda: actions.pick_plan(MODEL, LIMITS, HOME, actions.Spot(actions.DEFAULT_PICK_XYZ)),
    "pick and place": lambda: actions.pick_and_place(MODEL, LIMITS, HOME, actions.Spot(actions.DEFAULT_PICK_XYZ),
                                                     actions.Spot(actions.DEFAULT_PLACE_XYZ)),
}


def planning(repeat: int) -> None:
    print(f"planning time (median of {repeat}), plan duration, samples")
    for name, build in BUILDERS.items():
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            plan = build()
            times.append(time.perf_counter() - t0)
        samples = sum(len(s.trajectory) for s in plan.steps)
        print(f"  {name:16s} {statistics.median(times) * 1000:7.2f} ms   {plan.duration:6.2f} s   {samples:5d}")


async def streaming() -> None:
    from console.execution import Executor
    from console.link.serial_link import ArmLink, LinkState
    from console.link.virtual import start_sim

    sim = start_sim(debug=True)
    link = ArmLink(sim.path, 115200)
    task = asyncio.create_task(link.run())
    try:
        await link.wait_state(LinkState.UP, timeout=10)
        link.send_targets(servo.joints_to_pulses(MODEL, MODEL.home), 0)
        await link.wait_idle()
        await asyncio.sleep(0.3)
        ex = Executor(link, MODEL)
        limit_us = LIMITS.speed * np.array([j.servo.us_per_deg for j in MODEL.joints]) * 0.02
        print("streaming to armsim at 115200 baud (interval deviation from 20 ms; servo speed / limit)")
        joints = HOME
        for name in ("turn 40", "wave", "dance"):
            plan = {"turn 40": lambda q: actions.turn(MODEL, LIMITS, q, "left", 40),
                    "wave": lambda q: actions.wave(MODEL, LIMITS, q),
                    "dance": lambda q: actions.dance(MODEL, LIMITS, q)}[name](joints)
            skip = len(sim.debug_lines)
            shifts = ex.late_frames
            await ex.run(plan)
            await link.wait_idle()
            await asyncio.sleep(0.2)
            joints = plan.goal
            sends = np.diff(ex.send_times)
            dev = np.abs(sends - 0.02) * 1000
            frames, pulses = _trace(list(sim.debug_lines)[skip:])
            every = np.arange(frames[0], frames[-1] + 1)
            held = pulses[np.searchsorted(frames, every, side="right") - 1]
            per_frame = np.max(np.abs(np.diff(held, axis=0)) / limit_us)
            window = np.max(np.abs(held[10:] - held[:-10]) / (10 * limit_us))
            planned = max(float(np.max(np.abs(np.diff(s.trajectory.joints, axis=0)) / (LIMITS.speed * 0.02)))
                          for s in plan.steps if len(s.trajectory) > 1)
            print(f"  {name:8s} jitter p50 {np.percentile(dev, 50):5.2f} ms  p99 {np.percentile(dev, 99):5.2f} ms  "
                  f"max {dev.max():6.2f} ms  shifts {ex.late_frames - shifts:3d}  |  servo per frame "
                  f"{per_frame:4.2f}  over 10 frames {window:4.2f}  planned {planned:4.2f}")
    finally:
        await link.close()
        await task
        sim.stop()


def _trace(lines: list[str]) -> tuple[np.ndarray, np.ndarray]:
    frames, pulses = [], []
    for line in lines:
        m = re.match(r"frame=(\d+) pulses=([\d,]+)", line)
        if m:
            frames.append(int(m.group(1)))
            pulses.append([int(v) for v in m.group(2).split(",")])
    return np.array(frames), np.array(pulses, dtype=float)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--no-sim", action="store_true", help="skip the streaming part (no armsim needed)")
    args = parser.parse_args()
    planning(args.repeat)
    if not args.no_sim:
        asyncio.run(streaming())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
