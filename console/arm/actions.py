"""Named actions (pick, place, dance, wave, ...) as plans: labelled steps built from the motion primitives.

Why plans and not scripts that drive the arm: a plan is computed and checked completely (every sample,
every step) before the first setpoint leaves the console, so an action that would hit the table half way
is refused at once instead of stopping half done; and a plan is data, so the executor can report
progress per labelled step and stop it between any two frames.

Each action starts from the arm's current joints. Conventions worth knowing:
- While the gripper holds something (``holding``), whole-arm moves (home, park, poses, dance, wave, nod)
  keep the gripper where it is instead of swinging it to the pose's gripper angle.
- Pick and place approach from ``APPROACH_MM`` above the spot, with the gripper pointing as steeply down as
  the wrist allows (straight down first, then shallower in 10-15 degree steps: the Lynx 6 wrist cannot
  always point straight down), then go straight down and back up along vertical lines.
- Dance, wave and nod are choreographies of joint moves around fixed, safe poses, timed by the motion
  limits: at any speed scale they respect every limit, they just take longer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from console.arm import kinematics, motion
from console.arm.kinematics import Rejected
from console.arm.model import JOINTS, ArmModel
from console.arm.motion import MotionLimits
from console.arm.plan import GRIPPER, Plan, PlanBuilder, PlanStep

BASE = JOINTS.index("base")
WRIST = JOINTS.index("wrist")

#: Height of the approach point above a pick or place spot (mm).
APPROACH_MM = 50.0
#: Gripper pitches tried for pick and place, steepest first (degrees above horizontal).
APPROACH_PITCHES = (-90.0, -80.0, -70.0, -60.0, -45.0, -30.0, -15.0, 0.0)
#: Where "pick" and "place" without a spot work when no pose named "pick" / "place" is saved: in front of
#: the arm, on the table (fingertip height z = 20 mm, i.e. a small block's middle).
DEFAULT_PICK_XYZ = (180.0, 0.0, 20.0)
DEFAULT_PLACE_XYZ = (150.0, 120.0, 20.0)
#: Seconds to let the gripper settle on an object before lifting it.
GRIP_SETTLE_S = 0.3


# ------------------------------------------------------------------------------------------- whole arm


def _keep_gripper(goal: Sequence[float], current: Sequence[float], holding: bool) -> np.ndarray:
    out = np.asarray(goal, dtype=float).copy()
    if holding:
        out[GRIPPER] = current[GRIPPER]
    return out


def go_to(model: ArmModel, limits: MotionLimits, start: Sequence[float], goal: Sequence[float], label: str,
          holding: bool = False) -> Plan:
    """One joint move to a pose (home, park, a saved pose), keeping the gripper closed while holding."""
    b = PlanBuilder(model, limits, start)
    b.move_joints_clear(label, _keep_gripper(goal, start, holding))
    return b.plan(label)


def home(model: ArmModel, limits: MotionLimits, start: Sequence[float], holding: bool = False) -> Plan:
    return go_to(model, limits, start, model.home, "going home", holding)


def park(model: ArmModel, limits: MotionLimits, start: Sequence[float], holding: bool = False) -> Plan:
    return go_to(model, limits, start, model.park, "parking", holding)


def turn(model: ArmModel, limits: MotionLimits, start: Sequence[float], direction: str, degrees: float) -> Plan:
    """Turn the base left (counter-clockwise seen from above) or right by ``degrees``."""
    sign = {"left": 1.0, "right": -1.0}[direction]
    b = PlanBuilder(model, limits, start)
    b.nudge(f"turn {direction} {degrees:g} degrees", base=sign * degrees)
    return b.plan(f"turning {direction} {degrees:g} degrees")


# ----------------------------------------------------------------------------------------------- gripper


def grip(model: ArmModel, limits: MotionLimits, start: Sequence[float], word: str = "grip") -> Plan:
    """Close on an object and keep holding it ("grip" and "hold" do the same; the engine remembers it)."""
    b = PlanBuilder(model, limits, start)
    b.gripper("close gripper", model.gripper_closed_deg)
    b.pause("settle", GRIP_SETTLE_S)
    return b.plan("holding it" if word == "hold" else "gripping", holding_after=True)


def release(model: ArmModel, limits: MotionLimits, start: Sequence[float]) -> Plan:
    b = PlanBuilder(model, limits, start)
    b.gripper("open gripper", model.gripper_open_deg)
    return b.plan("releasing", holding_after=False)


# ---------------------------------------------------------------------------------------- pick and place


@dataclass(frozen=True)
class Spot:
    """Where to pick or place: a fingertip position, and the pitch to use (None: steepest that works)."""

    xyz: tuple[float, float, float]
    pitch: float | None = None
    name: str = ""

    @classmethod
    def from_joints(cls, model: ArmModel, joints: Sequence[float], name: str = "") -> Spot:
        tip = kinematics.forward(model, joints)
        return cls((tip.x, tip.y, tip.z), tip.pitch, name)

    def describe(self) -> str:
        if self.name:
            return self.name
        return "x {:.0f} y {:.0f} z {:.0f}".format(*self.xyz)


def _approach(model: ArmModel, limits: MotionLimits, spot: Spot, start: np.ndarray,
              gripper_deg: float) -> tuple[PlanBuilder, float]:
    """Builder already at the approach point above ``spot``, with the pitch chosen for the whole action."""
    x, y, z = spot.xyz
    pitches = (spot.pitch,) if spot.pitch is not None else APPROACH_PITCHES
    first: Rejected | None = None
    for pitch in pitches:
        try:
            above = kinematics.inverse(model, x, y, z + APPROACH_MM, pitch, start[4], previous_base=start[0])
            kinematics.inverse(model, x, y, z, pitch, start[4], previous_base=start[0])
            b = PlanBuilder(model, limits, start)
            goal = np.concatenate((above, [gripper_deg]))
            b.move_joints_clear(f"approach above {spot.describe()}", goal)
            # The vertical part must be a clean line too; check it here so a failure tries the next pitch.
            motion.cartesian_line(model, limits, b.joints, (x, y, z))
            return b, pitch
        except Rejected as err:
            first = first or err
    assert first is not None
    raise Rejected(first.code, f"I can't reach {spot.describe()} from above: {first.message}")


def pick(model: ArmModel, limits: MotionLimits, start: Sequence[float], spot: Spot) -> PlanBuilder:
    """Approach above, open, descend, close, lift. Returns the builder so pick-and-place can go on."""
    q0 = np.asarray(start, dtype=float)
    b, _ = _approach(model, limits, spot, q0, q0[GRIPPER])
    b.gripper("open gripper", model.gripper_open_deg)
    b.line("descend", spot.xyz)
    b.gripper("close gripper", model.gripper_closed_deg)
    b.pause("settle", GRIP_SETTLE_S)
    x, y, z = spot.xyz
    b.line("lift", (x, y, z + APPROACH_MM))
    return b


def place(model: ArmModel, limits: MotionLimits, start: Sequence[float], spot: Spot) -> PlanBuilder:
    """Approach above, descend, open, retreat."""
    q0 = np.asarray(start, dtype=float)
    b, _ = _approach(model, limits, spot, q0, q0[GRIPPER])
    b.line("descend", spot.xyz)
    b.gripper("open gripper", model.gripper_open_deg)
    x, y, z = spot.xyz
    b.line("retreat", (x, y, z + APPROACH_MM))
    return b


def pick_plan(model: ArmModel, limits: MotionLimits, start: Sequence[float], spot: Spot) -> Plan:
    return pick(model, limits, start, spot).plan(f"picking up at {spot.describe()}", holding_after=True)


def place_plan(model: ArmModel, limits: MotionLimits, start: Sequence[float], spot: Spot) -> Plan:
    return place(model, limits, start, spot).plan(f"placing at {spot.describe()}", holding_after=False)


def pick_and_place(model: ArmModel, limits: MotionLimits, start: Sequence[float], source: Spot,
                   target: Spot) -> Plan:
    """Pick at ``source``, carry, place at ``target``: one plan, checked end to end before it starts."""
    first = pick(model, limits, start, source)
    second = place(model, limits, first.joints, target)
    steps = [PlanStep(f"pick: {s.label}", s.trajectory) for s in first.steps]
    steps += [PlanStep(f"place: {s.label}", s.trajectory) for s in second.steps]
    return Plan(steps, f"moving it from {source.describe()} to {target.describe()}", holding_after=False)


# ------------------------------------------------------------------------------------------ choreography


def _stage(model: ArmModel, start: np.ndarray, holding: bool, **angles: float) -> np.ndarray:
    """A pose given as absolute angles for some joints, home for the others (gripper kept when holding)."""
    q = np.array(model.home, dtype=float)
    for name, value in angles.items():
        q[JOINTS.index(name)] = value
    return _keep_gripper(q, start, holding)


def dance(model: ArmModel, limits: MotionLimits, start: Sequence[float], holding: bool = False) -> Plan:
    """A short choreography around the home pose; it returns to where it started."""
    q0 = np.asarray(start, dtype=float)
    b = PlanBuilder(model, limits, q0)
    b.move_joints("to the stage", _stage(model, q0, holding))
    for side in (1.0, -1.0):
        b.move_joints("sway " + ("left" if side > 0 else "right"),
                      _stage(model, q0, holding, base=35.0 * side, shoulder=100.0, elbow=-70.0,
                             wrist=-20.0 * side, wrist_rotate=40.0 * side))
    b.move_joints("bow", _stage(model, q0, holding, shoulder=70.0, elbow=-100.0, wrist=-30.0))
    b.move_joints("stretch up", _stage(model, q0, holding, shoulder=110.0, elbow=-40.0, wrist=30.0))
    for i, roll in enumerate((45.0, -45.0, 0.0)):
        b.move_joints(f"twirl {i + 1}", _stage(model, q0, holding, shoulder=110.0, elbow=-40.0, wrist=30.0,
                                                wrist_rotate=roll))
    if not holding:
        b.gripper("snap open", model.gripper_open_deg)
        b.gripper("snap shut", model.gripper_closed_deg)
    b.move_joints("take a bow", _stage(model, q0, holding, shoulder=80.0, elbow=-110.0, wrist=-30.0))
    b.move_joints("back to the start", q0)
    return b.plan("dancing")


def wave(model: ArmModel, limits: MotionLimits, start: Sequence[float], holding: bool = False,
         times: int = 3) -> Plan:
    """Raise the forearm and wave the wrist; returns to where it started."""
    q0 = np.asarray(start, dtype=float)
    b = PlanBuilder(model, limits, q0)
    raised = dict(shoulder=95.0, elbow=-35.0, wrist=0.0)
    b.move_joints("raise the hand", _stage(model, q0, holding, **raised))
    if not holding:
        b.gripper("open the hand", model.gripper_open_deg)
    for i in range(times):
        b.nudge(f"wave {i + 1} out", wrist=30.0)
        b.nudge(f"wave {i + 1} back", wrist=-30.0)
    b.move_joints("back to the start", q0)
    return b.plan("waving")


def nod(model: ArmModel, limits: MotionLimits, start: Sequence[float], holding: bool = False,
        times: int = 2) -> Plan:
    """Tip the wrist down and up around the current pose (around home if there is no room here)."""
    q0 = np.asarray(start, dtype=float)
    try:
        return _nod_from(model, limits, q0, q0, times)
    except Rejected:
        return _nod_from(model, limits, q0, _keep_gripper(model.home, q0, holding), times)


def _nod_from(model: ArmModel, limits: MotionLimits, q0: np.ndarray, centre: np.ndarray, times: int) -> Plan:
    b = PlanBuilder(model, limits, q0)
    if np.any(centre != q0):
        b.move_joints("to home", centre)
    for i in range(times):
        b.nudge(f"nod {i + 1} down", wrist=-20.0)
        b.nudge(f"nod {i + 1} up", wrist=20.0)
    if np.any(centre != q0):
        b.move_joints("back to the start", q0)
    return b.plan("nodding")


# -------------------------------------------------------------------------------------------- sequences


@dataclass(frozen=True)
class Waypoint:
    """A resolved sequence step: where to go, what to call it, how long to stay."""

    label: str
    joints: tuple[float, ...]
    pause_s: float = 0.0


def play_sequence(model: ArmModel, limits: MotionLimits, start: Sequence[float], name: str,
                  waypoints: Sequence[Waypoint], loops: int | None = 1) -> Plan:
    """Visit the waypoints in order ``loops`` times (None: until stopped), pausing where asked.

    Finite loops are spelled out as steps (so progress counts them); "until stopped" puts one pass from
    the last waypoint back round in ``loop_steps``, which the executor repeats.
    """
    if not waypoints:
        raise ValueError("a sequence needs at least one waypoint")
    b = PlanBuilder(model, limits, start)
    passes = 1 if loops is None else loops
    if passes < 1:
        raise ValueError("loops must be at least 1 (or None for until stopped)")
    for n in range(passes):
        _visit(b, waypoints, n + 1, passes if loops is not None else None)
    plan_steps = list(b.steps)
    loop_steps: list[PlanStep] = []
    if loops is None:
        first_loop = len(b.steps)
        _visit(b, waypoints, 0, None)
        loop_steps = b.steps[first_loop:]
    how = "until stopped" if loops is None else ("once" if loops == 1 else f"{loops} times")
    return Plan(plan_steps, f"playing {name} {how}", loop_steps=loop_steps)


def _visit(b: PlanBuilder, waypoints: Sequence[Waypoint], n: int, total: int | None) -> None:
    for i, wp in enumerate(waypoints, 1):
        prefix = f"pass {n}/{total}: " if total and total > 1 else ""
        b.move_joints_clear(f"{prefix}step {i}/{len(waypoints)}: {wp.label}", wp.joints)
        if wp.pause_s > 0:
            b.pause(f"{prefix}pause at {wp.label}", wp.pause_s)
