"""Intent + where the arm is -> a checked ``Plan``, or a ``Rejection`` that says why not in one sentence.

Why one function between words and motion: every way of commanding the arm (voice, typed text, scripts,
the pose editor's "go to") goes through ``plan``, so the same checks apply to all of them, and the arm never
moves on a command the planner could not fully plan. Nothing is clamped or rescaled: a jog past a joint
limit, a line out of reach or a pose below the table is refused with the reason, which the engine shows and
speaks ("I can't reach that: target is 12.0 mm beyond reach").

The planner handles the motion intents (jog, move, move_to, gripper, goto_pose, action, play_sequence).
Speed, stop, listening and status belong to the engine; ``apply_speed`` and ``save_current_pose`` are small
helpers for two of them. Directions (one table each, documented in docs/actions.md):
- jog: positive joint angles are base left (counter-clockwise from above), shoulder/elbow/wrist up, wrist
  rotate counter-clockwise (seen from behind the gripper), gripper open.
- move: in the arm's own frame: forward/back along the direction the arm faces (away from / toward the
  base), left/right square to it, up/down vertical. With the base at 0 these are +x/-x, +y/-y, +z/-z.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from console.arm import actions, kinematics, safety
from console.arm.actions import Spot, Waypoint
from console.arm.kinematics import Rejected
from console.arm.model import JOINTS, ArmModel
from console.arm.motion import MotionLimits
from console.arm.plan import Plan, PlanBuilder, PlanStep
from console.arm.poses import PoseError, PoseStore, normalise_name
from console.arm.undo import Before
from console.errors import UserError
from console.intent import Intent, Rejection

__all__ = ["Plan", "PlanStep", "PlanContext", "plan", "undo_plan", "needs_confirmation", "apply_speed", "save_current_pose",
           "JOG_SIGNS", "MOVE_DIRECTIONS", "SPEED_STEPS"]

GRIPPER = JOINTS.index("gripper")

#: Jog direction words -> sign of the joint angle change (the gripper's depends on the model, see _jog_sign).
JOG_SIGNS: dict[tuple[str, str], float] = {
    ("base", "left"): +1.0,
    ("base", "right"): -1.0,
    ("shoulder", "up"): +1.0,
    ("shoulder", "down"): -1.0,
    ("elbow", "up"): +1.0,
    ("elbow", "down"): -1.0,
    ("wrist", "up"): +1.0,
    ("wrist", "down"): -1.0,
    ("wrist_rotate", "counterclockwise"): +1.0,
    ("wrist_rotate", "clockwise"): -1.0,
}

#: Move direction words -> unit vector in the arm's frame (forward = where the base points, left, up).
MOVE_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0),
    "back": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
    "up": (0.0, 0.0, 1.0),
    "down": (0.0, 0.0, -1.0),
}

#: "faster" / "slower" walk this ladder of speed scales.
SPEED_STEPS = (0.1, 0.25, 0.5, 0.75, 1.0)
MIN_SPEED_PERCENT = 5

# --- confirmation thresholds: the one place they live ---------------------------------------------------
#: A move where some arm joint turns at least this far ...
CONFIRM_LARGE_MOVE_DEG = 75.0
#: ... at a speed scale of at least this asks first.
CONFIRM_FAST_SCALE = 0.75
#: Opening the gripper by more than this while holding something ...
CONFIRM_RELEASE_DEG = 2.0
#: ... with the fingertip more than this above the lowest point it may reach (z_min, the table plus its
#: margin) asks first: the object would drop. Placing it on the table (pick/place spots are low) does not.
CONFIRM_RELEASE_ABOVE_MM = 30.0

#: Pitches tried for move_to when the current one cannot reach the target: closest first, within +-90.
_PITCH_SEARCH_STEP = 15.0


@dataclass
class PlanContext:
    """What the planner needs to know about the world right now."""

    model: ArmModel
    limits: MotionLimits
    current_joints: np.ndarray
    poses: PoseStore | None = None
    holding: bool = False
    #: Override the default pick / place spots (x, y, z mm) when no pose "pick" / "place" is saved.
    pick_spot: tuple[float, float, float] | None = None
    place_spot: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        self.current_joints = np.asarray(self.current_joints, dtype=float)


class _Refusal(Exception):
    """Internal: a reason to refuse, raised from deep inside a handler and turned into a Rejection."""


def plan(intent: Intent, context: PlanContext) -> Plan | Rejection:
    """Plan a motion intent completely (every sample checked) or say why it cannot be done."""
    handler = _HANDLERS.get(intent.name)
    if handler is None:
        return Rejection(intent.text, f"'{intent.name}' is not a motion command")
    try:
        result = handler(intent.slots, context)
    except _Refusal as err:
        return Rejection(intent.text, str(err))
    except Rejected as err:
        return Rejection(intent.text, f"I can't do that: {err.message}")
    except UserError as err:  # unknown pose or sequence, bad name
        return Rejection(intent.text, str(err))
    result.needs_confirmation = needs_confirmation(result, context)
    return result


# ---------------------------------------------------------------------------------------------- handlers


def _jog_sign(model: ArmModel, joint: str, direction: str) -> float:
    if joint == "gripper":
        if direction in ("open", "close"):
            return model.gripper_opening if direction == "open" else -model.gripper_opening
    elif (joint, direction) in JOG_SIGNS:
        return JOG_SIGNS[(joint, direction)]
    raise _Refusal(f"I don't know how to move the {joint.replace('_', ' ')} {direction}")


def _plan_jog(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    joint = str(slots["joint"])
    if joint not in JOINTS:
        raise _Refusal(f"there is no joint called {joint}")
    direction = str(slots["direction"])
    degrees = float(slots.get("degrees", 10))
    if not degrees > 0:
        raise _Refusal("a jog needs a positive number of degrees")
    i = JOINTS.index(joint)
    spec = ctx.model.joints[i]
    now = float(ctx.current_joints[i])
    target = now + _jog_sign(ctx.model, joint, direction) * degrees
    name = joint.replace("_", " ")
    if not spec.contains(target):
        edge = spec.max_deg if target > now else spec.min_deg
        room = abs(edge - now)
        if room < 0.05:
            raise _Refusal(f"the {name} is already at its limit ({edge:.0f} degrees)")
        raise _Refusal(f"the {name} can only go {room:.0f} more degrees {direction} (limit {edge:.0f})")
    goal = ctx.current_joints.copy()
    goal[i] = target
    b = PlanBuilder(ctx.model, ctx.limits, ctx.current_joints)
    b.move_joints(f"{name} {direction} {degrees:g}", goal)
    holding_after = False if (joint == "gripper" and direction == "open" and ctx.holding) else None
    return b.plan(_jog_words(joint, direction, degrees), holding_after=holding_after)


def _jog_words(joint: str, direction: str, degrees: float) -> str:
    if joint == "wrist_rotate":
        return f"rotating the wrist {direction} {degrees:g} degrees"
    if joint == "gripper":
        return f"{'opening' if direction == 'open' else 'closing'} the gripper {degrees:g} degrees"
    if joint == "base":
        return f"turning {direction} {degrees:g} degrees"
    return f"moving the {joint} {direction} {degrees:g} degrees"


def _plan_move(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    direction = str(slots["direction"])
    if direction not in MOVE_DIRECTIONS:
        raise _Refusal(f"I can't move {direction}: directions are {', '.join(MOVE_DIRECTIONS)}")
    mm = float(slots.get("mm", 20))
    if not mm > 0:
        raise _Refusal("a move needs a positive distance")
    heading = math.radians(float(ctx.current_joints[0]))
    fx, fy, fz = MOVE_DIRECTIONS[direction]
    dx = fx * math.cos(heading) - fy * math.sin(heading)
    dy = fx * math.sin(heading) + fy * math.cos(heading)
    tip = kinematics.forward(ctx.model, ctx.current_joints)
    goal = (tip.x + mm * dx, tip.y + mm * dy, tip.z + mm * fz)
    b = PlanBuilder(ctx.model, ctx.limits, ctx.current_joints)
    try:
        b.line(f"{direction} {mm:g} mm", goal)
    except Rejected as err:
        raise _Refusal(f"I can't move {mm:g} mm {direction}: {err.message}") from err
    return b.plan(f"moving {direction} {mm:g} millimeters")


def _solve_with_nearby_pitch(model: ArmModel, xyz: tuple[float, float, float], pitch: float | None,
                             current: np.ndarray) -> np.ndarray:
    """IK for xyz, at ``pitch`` if given, else at the current pitch or the nearest one that works."""
    tip = kinematics.forward(model, current)
    if pitch is not None:
        candidates = [pitch]
    else:
        base = round(tip.pitch / _PITCH_SEARCH_STEP) * _PITCH_SEARCH_STEP
        offsets = sorted({0.0, *(k * _PITCH_SEARCH_STEP for k in range(-12, 13))}, key=abs)
        candidates = [tip.pitch] + [base + o for o in offsets if -90.0 <= base + o <= 90.0]
    first: Rejected | None = None
    for p in candidates:
        try:
            q = kinematics.inverse(model, *xyz, p, current[4], previous_base=float(current[0]))
            return np.concatenate((q, [current[GRIPPER]]))
        except Rejected as err:
            first = first or err
    assert first is not None
    raise first


def _plan_move_to(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    xyz = (float(slots["x"]), float(slots["y"]), float(slots["z"]))
    pitch = float(slots["pitch"]) if slots.get("pitch") is not None else None
    try:
        goal = _solve_with_nearby_pitch(ctx.model, xyz, pitch, ctx.current_joints)
    except Rejected as err:
        raise _Refusal(f"I can't reach that: {err.message}") from err
    b = PlanBuilder(ctx.model, ctx.limits, ctx.current_joints)
    b.move_joints_clear("move to x {:.0f} y {:.0f} z {:.0f}".format(*xyz), goal)
    return b.plan("moving to x {:.0f}, y {:.0f}, z {:.0f}".format(*xyz))


def _plan_gripper(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    action = str(slots["action"])
    if action not in ("open", "close"):
        raise _Refusal(f"the gripper can open or close, not {action}")
    b = PlanBuilder(ctx.model, ctx.limits, ctx.current_joints)
    angle = ctx.model.gripper_open_deg if action == "open" else ctx.model.gripper_closed_deg
    b.gripper(f"{action} gripper", angle)
    holding_after = False if action == "open" else None
    return b.plan("opening the gripper" if action == "open" else "closing the gripper", holding_after)


def _pose_joints(ctx: PlanContext, name: str) -> tuple[str, np.ndarray]:
    """A saved pose, else the built-in home and park."""
    clean = normalise_name(name)
    found = ctx.poses.find(clean) if ctx.poses is not None else None
    if found is not None:
        _refuse_unsafe_pose(ctx.model, f"pose '{clean}'", found)
        return clean, found
    if clean in ("home", "park"):
        return clean, np.array(getattr(ctx.model, clean))
    if ctx.poses is None:
        raise _Refusal("no pose file is open")
    ctx.poses.get(clean)  # raises PoseError with the list of known poses
    raise AssertionError("unreachable")  # pragma: no cover


def _refuse_unsafe_pose(model: ArmModel, what: str, joints: Any) -> None:
    """A pose written by hand can be anywhere: say how far the pose itself is outside, before any planning
    (the motion check would name the first unsafe sample on the way, a number that means nothing)."""
    problems = safety.check_joints(model, list(joints))
    if problems:
        raise _Refusal(f"{what} is outside the arm's limits: {'; '.join(problems)}")


def _plan_goto_pose(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    name, joints = _pose_joints(ctx, slots["pose"])
    spoken = f"pose {name}" if name.isdigit() else name
    plan_ = actions.go_to(ctx.model, ctx.limits, ctx.current_joints, joints, f"moving to {spoken}", ctx.holding)
    return plan_


def _spot(slots: dict[str, Any], ctx: PlanContext, role: str, prefix: str = "") -> Spot:
    """Where pick/place happens: x/y/z slots, else a pose slot, else the pose named after the action, else
    the configured spot, else the built-in default in front of the arm."""
    keys = [prefix + k for k in ("x", "y", "z")]
    if all(slots.get(k) is not None for k in keys):
        pitch = slots.get(prefix + "pitch")
        return Spot(tuple(float(slots[k]) for k in keys), float(pitch) if pitch is not None else None)  # type: ignore[arg-type]
    pose = slots.get(prefix + "pose")
    if pose:
        name, joints = _pose_joints(ctx, pose)
        return Spot.from_joints(ctx.model, joints, f"pose {name}" if name.isdigit() else name)
    saved = ctx.poses.find(role) if ctx.poses is not None else None
    if saved is not None:
        return Spot.from_joints(ctx.model, saved, f"the {role} pose")
    configured = ctx.pick_spot if role == "pick" else ctx.place_spot
    default = actions.DEFAULT_PICK_XYZ if role == "pick" else actions.DEFAULT_PLACE_XYZ
    return Spot(tuple(configured or default), None, f"the {role} spot")  # type: ignore[arg-type]


def _spot_below(ctx: PlanContext) -> Spot:
    """ "Put it down here": on the table under the fingertip, at the place spot's height."""
    tip = kinematics.forward(ctx.model, ctx.current_joints)
    height = (ctx.place_spot or actions.DEFAULT_PLACE_XYZ)[2]
    return Spot((tip.x, tip.y, height), None, "the spot below")


def _plan_action(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    name = str(slots["name"])
    m, lim, q, holding = ctx.model, ctx.limits, ctx.current_joints, ctx.holding
    if name == "home":
        return actions.home(m, lim, q, holding)
    if name == "park":
        return actions.park(m, lim, q, holding)
    if name in ("grip", "hold"):
        return actions.grip(m, lim, q, name)
    if name == "release":
        return actions.release(m, lim, q)
    if name == "dance":
        return actions.dance(m, lim, q, holding)
    if name == "wave":
        return actions.wave(m, lim, q, holding)
    if name == "nod":
        return actions.nod(m, lim, q, holding)
    if name == "turn":
        direction = str(slots.get("direction", "left"))
        if direction not in ("left", "right"):
            raise _Refusal(f"I can turn left or right, not {direction}")
        return actions.turn(m, lim, q, direction, float(slots.get("degrees", 30)))
    if name == "pick":
        return _refuse_unreachable(lambda: actions.pick_plan(m, lim, q, _spot(slots, ctx, "pick")))
    if name == "place":
        return _refuse_unreachable(lambda: actions.place_plan(m, lim, q, _spot(slots, ctx, "place")))
    if name == "place_here":
        return _refuse_unreachable(lambda: actions.place_plan(m, lim, q, _spot_below(ctx)))
    if name in ("pick_place", "pick_and_place"):
        source = _spot(slots, ctx, "pick", "from_")
        target = _spot(slots, ctx, "place", "to_")
        return _refuse_unreachable(lambda: actions.pick_and_place(m, lim, q, source, target))
    raise _Refusal(f"I don't know the action '{name}'")


def _refuse_unreachable(build: Callable[[], Plan]) -> Plan:
    try:
        return build()
    except Rejected as err:
        raise _Refusal(err.message) from err


def _plan_sequence(slots: dict[str, Any], ctx: PlanContext) -> Plan:
    if ctx.poses is None:
        raise _Refusal("no pose file is open")
    name = str(slots.get("sequence") or slots.get("name"))
    steps = ctx.poses.get_sequence(name)
    loops_raw = slots.get("loops", 1)
    loops = None if loops_raw in (None, 0, "forever", "until stopped") else int(loops_raw)
    if loops is not None and loops < 1:
        raise _Refusal("a sequence plays at least once")
    waypoints = [Waypoint(step.describe(), tuple(ctx.poses.resolve_step(step)), step.pause_s) for step in steps]
    for i, waypoint in enumerate(waypoints, 1):
        _refuse_unsafe_pose(ctx.model, f"step {i} of sequence '{name}' ({waypoint.label})", waypoint.joints)
    if ctx.holding:
        waypoints = [Waypoint(w.label, w.joints[:GRIPPER] + (float(ctx.current_joints[GRIPPER]),), w.pause_s)
                     for w in waypoints]
    return actions.play_sequence(ctx.model, ctx.limits, ctx.current_joints, name, waypoints, loops)


_HANDLERS: dict[str, Callable[[dict[str, Any], PlanContext], Plan]] = {
    "jog": _plan_jog,
    "move": _plan_move,
    "move_to": _plan_move_to,
    "gripper": _plan_gripper,
    "goto_pose": _plan_goto_pose,
    "action": _plan_action,
    "play_sequence": _plan_sequence,
}


def undo_plan(context: PlanContext, before: Before) -> Plan | Rejection:
    """Back to the pose before the last motion, gripper included, by a checked joint move.

    Undo never opens a gripper that holds something without asking, wherever the arm is.
    """
    try:
        result = actions.go_to(context.model, context.limits, context.current_joints, before.joints,
                               f"undoing {before.label}", holding=False)
    except Rejected as err:
        return Rejection("undo", f"I can't go back: {err.message}")
    except UserError as err:
        return Rejection("undo", f"I can't go back: {err}")
    result.holding_after = before.holding
    opens = ((before.joints[GRIPPER] - context.current_joints[GRIPPER]) * context.model.gripper_opening
             > CONFIRM_RELEASE_DEG)
    if context.holding and opens:
        result.needs_confirmation = "undo would open the gripper that holds something: say yes to let it go, or cancel"
    else:
        result.needs_confirmation = needs_confirmation(result, context)
    return result


# ------------------------------------------------------------------------------------------ confirmation


def needs_confirmation(plan_: Plan, context: PlanContext) -> str | None:
    """The question to ask before running the plan, or None. Thresholds: the CONFIRM_* constants above.

    Asks where a person would want to be asked: (1) the gripper would open while it holds something, in mid
    air (the object would drop; putting it down on the table is what "place" is for); (2) some arm joint
    would turn CONFIRM_LARGE_MOVE_DEG or more in one step at CONFIRM_FAST_SCALE or more of full speed;
    (3) a sequence would play until stopped.
    """
    if context.holding:
        height = _release_height(plan_, context)
        if height is not None and height > context.model.z_min + CONFIRM_RELEASE_ABOVE_MM:
            return (f"you are holding something and it would drop from {height - context.model.z_min:.0f} mm "
                    "above the table: say yes to let it go, or cancel")
    largest = max((float(np.max(np.abs(step.trajectory.joints[-1, :GRIPPER] - step.trajectory.joints[0, :GRIPPER])))
                   for step in plan_.all_steps()), default=0.0)
    if largest >= CONFIRM_LARGE_MOVE_DEG and context.limits.speed_scale >= CONFIRM_FAST_SCALE:
        return (f"that is a large move ({largest:.0f} degrees) at {context.limits.speed_scale * 100:.0f} % "
                f"speed: say yes to go ahead, or cancel")
    if plan_.loop_steps:
        return "that plays until you say stop: say yes to start it, or cancel"
    return None


def _release_height(plan_: Plan, context: PlanContext) -> float | None:
    """The fingertip's height where the gripper first opens past CONFIRM_RELEASE_DEG, or None if it never does."""
    for step in plan_.all_steps():
        joints = step.trajectory.joints
        travel = (joints[:, GRIPPER] - joints[0, GRIPPER]) * context.model.gripper_opening
        opened = np.flatnonzero(travel > CONFIRM_RELEASE_DEG)
        if opened.size:
            return kinematics.forward(context.model, joints[opened[0]]).z
    return None


# ---------------------------------------------------------------------------------------- engine helpers


def apply_speed(limits: MotionLimits, intent: Intent) -> tuple[MotionLimits, str] | Rejection:
    """The new limits for a ``speed`` intent and the reply to say, or a Rejection."""
    if "percent" in intent.slots:
        percent = float(intent.slots["percent"])
        if not MIN_SPEED_PERCENT <= percent <= 100:
            return Rejection(intent.text, f"speed must be between {MIN_SPEED_PERCENT} and 100 percent")
        scale = percent / 100.0
    else:
        change = str(intent.slots.get("change"))
        steps = 2 if change.startswith("much_") else 1  # "much faster": two rungs of the ladder
        now = limits.speed_scale
        if change.endswith("faster"):
            higher = [s for s in SPEED_STEPS if s > now + 1e-9]
            if not higher:
                return Rejection(intent.text, "already at full speed")
            scale = higher[min(steps, len(higher)) - 1]
        elif change.endswith("slower"):
            lower = [s for s in SPEED_STEPS if s < now - 1e-9]
            if not lower:
                return Rejection(intent.text, f"already at the slowest speed ({now * 100:.0f} percent)")
            scale = lower[-min(steps, len(lower))]
        else:
            return Rejection(intent.text, "say a speed in percent, faster or slower")
    return limits.with_scale(scale), f"speed {scale * 100:.0f} percent"


def save_current_pose(context: PlanContext, name: str) -> str:
    """Save where the arm is under ``name``; returns the reply. Raises PoseError (a UserError) if refused."""
    if context.poses is None:
        raise PoseError("no pose file is open")
    stored = context.poses.save(name, context.current_joints)
    return f"saved pose {stored}" if not stored.startswith("pose ") else f"saved {stored}"
