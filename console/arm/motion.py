"""Trajectories: how the arm gets from here to there, sampled at the servo frame rate.

Why this module exists: a servo told to jump 90 degrees slams at full speed, shakes the arm and may drop what
it holds. Every motion the console makes is therefore a ``Trajectory`` computed here, ahead of time, with
smooth timing and per-joint speed and acceleration limits, and checked sample by sample (joint limits, reach,
table) before the first setpoint is sent. A motion that cannot be made safely raises
``kinematics.Rejected``; it is never clipped or rescaled into something the operator did not ask for.

Timing law: minimum jerk, ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``. It starts and ends at rest with zero
acceleration, so consecutive moves join without a jolt, and its peaks are known in closed form
(velocity 1.875 D/T, acceleration 10/sqrt(3) D/T^2 ~ 5.774 D/T^2), which gives the shortest duration that
respects every joint's limits directly. In a joint move all joints share the duration of the slowest one, so
they arrive together and the path is a straight line in joint space.

Speed scale ``s`` (0 < s <= 1, the operator's "speed fifty percent"): it stretches time by 1/s, so the
velocity limit is multiplied by s and the acceleration limit by s^2. Every move at 50 % takes exactly twice as
long as at 100 %, which is what people expect.

Discretisation: the samples are exact points of the continuous profile and the duration is rounded *up* to a
whole number of frames, so by the mean value theorem the finite-difference velocity ``(q[i+1] - q[i]) / dt``
and acceleration ``(q[i+1] - 2 q[i] + q[i-1]) / dt^2`` (with the arm at rest before the first and after the
last sample) never exceed the continuous peaks: the limits hold for the samples themselves, up to float
rounding (``LIMIT_TOLERANCE``). On the wire, pulses are whole microseconds; at 10 us/deg that is 0.05 degree
of rounding per sample (documented in docs/actions.md and allowed for in the wire tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console.arm import kinematics, safety
from console.arm.kinematics import Rejected
from console.arm.model import JOINTS, ArmModel

FRAME_S = 0.02  # one servo frame: 50 Hz

#: Relative float tolerance of the limit checks (the samples obey the limits exactly, up to rounding).
LIMIT_TOLERANCE = 1e-9

#: Min-jerk peak factors: peak velocity = VEL_PEAK * D / T, peak acceleration = ACC_PEAK * D / T^2.
VEL_PEAK = 1.875
ACC_PEAK = 10.0 / math.sqrt(3.0)

#: Defaults, deliberately well below the HS-422's no-load ~286 deg/s (0.21 s / 60 deg at 4.8 V): under load,
#: with a payload and on 4.8 V, a servo asked for its no-load speed lags and the arm overshoots.
#: Order: base, shoulder, elbow, wrist, wrist_rotate, gripper.
#: The same numbers as the config's [motion] defaults (console/config.py), so code and config agree.
DEFAULT_MAX_SPEED_DEG_S = (120.0, 90.0, 120.0, 150.0, 180.0, 180.0)
DEFAULT_MAX_ACCEL_DEG_S2 = (400.0, 300.0, 400.0, 500.0, 600.0, 600.0)

#: Cartesian lines are planned on this many path points per 10 mm (IK is cheap: ~0.1 us per point).
_LINE_SAMPLES_PER_10MM = 4
#: A joint that moves more than this between two neighbouring path points is a branch flip, not a line.
_LINE_MAX_JUMP_DEG = 15.0


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint speed and acceleration limits and the operator's global speed scale."""

    max_speed_deg_s: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_MAX_SPEED_DEG_S))
    max_accel_deg_s2: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_MAX_ACCEL_DEG_S2))
    speed_scale: float = 1.0

    def __post_init__(self) -> None:
        speed = np.asarray(self.max_speed_deg_s, dtype=float).reshape(-1)
        accel = np.asarray(self.max_accel_deg_s2, dtype=float).reshape(-1)
        if speed.shape != (len(JOINTS),) or accel.shape != (len(JOINTS),):
            raise ValueError(f"speed and acceleration limits need {len(JOINTS)} values each")
        if np.any(speed <= 0) or np.any(accel <= 0) or not np.all(np.isfinite(speed + accel)):
            raise ValueError("speed and acceleration limits must be positive numbers")
        if not 0.0 < self.speed_scale <= 1.0:
            raise ValueError(f"speed scale must be in (0, 1], got {self.speed_scale}")
        object.__setattr__(self, "max_speed_deg_s", speed)
        object.__setattr__(self, "max_accel_deg_s2", accel)

    @property
    def speed(self) -> np.ndarray:
        """Effective per-joint speed limit at the current scale (deg/s)."""
        return self.max_speed_deg_s * self.speed_scale

    @property
    def accel(self) -> np.ndarray:
        """Effective per-joint acceleration limit at the current scale (deg/s^2): time stretches by 1/s."""
        return self.max_accel_deg_s2 * self.speed_scale**2

    def with_scale(self, speed_scale: float) -> MotionLimits:
        return MotionLimits(self.max_speed_deg_s, self.max_accel_deg_s2, speed_scale)

    @classmethod
    def from_config(cls, section: Any) -> MotionLimits:
        """From the config's [motion] section (any object with the attributes below; missing = default).

        Accepts ``max_speed_deg_s`` / ``max_accel_deg_s2`` either as six numbers in JOINTS order or as a
        mapping joint name -> value, and ``speed_scale`` (0..1) or ``speed_percent`` (1..100).
        """
        speed = _per_joint(getattr(section, "max_speed_deg_s", None), DEFAULT_MAX_SPEED_DEG_S)
        accel = _per_joint(getattr(section, "max_accel_deg_s2", None), DEFAULT_MAX_ACCEL_DEG_S2)
        scale = getattr(section, "speed_scale", None)
        if scale is None and getattr(section, "speed_percent", None) is not None:
            scale = float(section.speed_percent) / 100.0
        return cls(speed, accel, float(scale) if scale is not None else 1.0)


def _per_joint(value: Any, default: Sequence[float]) -> np.ndarray:
    if value is None:
        return np.array(default, dtype=float)
    if isinstance(value, dict):
        return np.array([float(value.get(name, d)) for name, d in zip(JOINTS, default)])
    return np.array([float(v) for v in value])


@dataclass(frozen=True)
class Trajectory:
    """Joint vectors sampled every ``dt`` seconds: ``joints[0]`` is the start, ``joints[-1]`` the goal.

    ``times`` start at 0. A trajectory with one sample is "already there" (nothing to send but the goal).
    """

    times: np.ndarray
    joints: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        joints = np.asarray(self.joints, dtype=float)
        if joints.ndim != 2 or joints.shape[1] != len(JOINTS) or times.shape != (joints.shape[0],):
            raise ValueError(f"a trajectory needs times (N,) and joints (N, {len(JOINTS)})")
        if joints.shape[0] == 0:
            raise ValueError("a trajectory needs at least one sample")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "joints", joints)

    @property
    def start(self) -> np.ndarray:
        return self.joints[0]

    @property
    def goal(self) -> np.ndarray:
        return self.joints[-1]

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def dt(self) -> float:
        return float(self.times[1] - self.times[0]) if len(self.times) > 1 else FRAME_S

    def __len__(self) -> int:
        return int(self.joints.shape[0])


# --------------------------------------------------------------------------------------------------------
# Timing law


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Normalised position 0..1 of the minimum-jerk profile at normalised times tau in [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def min_jerk_duration(delta: np.ndarray, limits: MotionLimits) -> float:
    """Shortest duration (s) in which every joint covers ``delta`` (deg) within its speed and accel limits."""
    d = np.abs(np.asarray(delta, dtype=float))
    by_speed = VEL_PEAK * d / limits.speed
    by_accel = np.sqrt(ACC_PEAK * d / limits.accel)
    return float(np.max(np.maximum(by_speed, by_accel)))


def _frames(duration: float, dt: float) -> int:
    """Whole frames covering ``duration``, rounded up (rounding up only lowers speed and acceleration)."""
    return max(1, math.ceil(duration / dt - 1e-9))


def hold(joints: Sequence[float], seconds: float, dt: float = FRAME_S) -> Trajectory:
    """Stay at ``joints`` for ``seconds`` (a pause in a sequence, a gripper settling)."""
    q = np.asarray(joints, dtype=float)
    n = _frames(seconds, dt) + 1 if seconds > 0 else 1
    return Trajectory(np.arange(n) * dt, np.tile(q, (n, 1)))


# --------------------------------------------------------------------------------------------------------
# Primitives


def joint_move(
    model: ArmModel,
    limits: MotionLimits,
    start: Sequence[float],
    goal: Sequence[float],
    dt: float = FRAME_S,
) -> Trajectory:
    """Straight line in joint space with min-jerk timing; all joints arrive together.

    Raises ``Rejected`` if the goal or any sample on the way breaks a joint limit or goes below the table
    (a joint-space line between two safe poses can still sweep the elbow through the table).
    """
    q0 = np.asarray(start, dtype=float)
    q1 = np.asarray(goal, dtype=float)
    _require_vector(q0, "start")
    _require_vector(q1, "goal")
    delta = q1 - q0
    if not np.any(delta):
        traj = Trajectory(np.zeros(1), q1.reshape(1, -1))
    else:
        n = _frames(min_jerk_duration(delta, limits), dt)
        times = np.arange(n + 1) * dt
        s = min_jerk(times / times[-1])
        joints = q0 + s[:, None] * delta
        joints[-1] = q1
        traj = Trajectory(times, joints)
    ensure_safe(model, traj)
    return traj


def cartesian_line(
    model: ArmModel,
    limits: MotionLimits,
    start_joints: Sequence[float],
    goal_tip: Any,
    dt: float = FRAME_S,
) -> Trajectory:
    """Straight fingertip line from where the arm is to ``goal_tip``, via the closed-form IK.

    ``goal_tip`` is a ``kinematics.Tip`` or a sequence ``(x, y, z[, pitch[, roll]])`` in mm / degrees;
    pitch and roll default to the start's, so a plain "move up 30 mm" keeps the gripper's attitude.
    Position, pitch and roll are interpolated together along the path; the gripper joint is kept.

    The path is solved first on a fine, time-free grid (so the duration can honour every joint's speed and
    acceleration, which depend on how IK maps the line into joint space), then sampled at ``dt`` and
    solved again at the exact sample points. Raises ``Rejected`` naming how far along the line it fails.
    """
    q0 = np.asarray(start_joints, dtype=float)
    _require_vector(q0, "start")
    tip0 = kinematics.forward(model, q0)
    p0 = np.array([tip0.x, tip0.y, tip0.z, tip0.pitch, q0[4]])
    p1 = _goal_vector(goal_tip, p0)
    length = float(np.linalg.norm(p1[:3] - p0[:3]))
    turn = float(np.max(np.abs(p1[3:] - p0[3:])))
    if length < 1e-6 and turn < 1e-6:
        traj = Trajectory(np.zeros(1), q0.reshape(1, -1))
        ensure_safe(model, traj)
        return traj

    # 1. The path on a time-free grid in the path parameter u in [0, 1].
    m = max(16, int(math.ceil((length / 10.0 + turn / 10.0) * _LINE_SAMPLES_PER_10MM)))
    u = np.linspace(0.0, 1.0, m + 1)
    q_path = _solve_line(model, q0, p0, p1, u, length, check_jumps=True)

    # 2. Duration from the joint-space derivatives: qdot = q'(u) s'(tau)/T, qddot = (q'' s'^2 + q' s'')/T^2.
    du = u[1] - u[0]
    dq = np.gradient(q_path, du, axis=0)
    ddq = np.gradient(dq, du, axis=0)
    tau = _inverse_min_jerk(u)
    s1 = 30.0 * tau**2 * (1.0 - tau) ** 2
    s2 = 60.0 * tau - 180.0 * tau**2 + 120.0 * tau**3
    t_speed = np.max(np.abs(dq * s1[:, None]) / limits.speed)
    t_accel = math.sqrt(float(np.max(np.abs(ddq * (s1**2)[:, None] + dq * s2[:, None]) / limits.accel)))
    duration = max(t_speed, t_accel, dt)

    # 3. Sample in time, solve exactly at the samples, and stretch until the samples obey the limits (the
    #    grid derivatives are estimates; a few percent more time fixes any shortfall).
    for _ in range(8):
        n = _frames(duration, dt)
        times = np.arange(n + 1) * dt
        s = min_jerk(times / times[-1])
        joints = _solve_line(model, q0, p0, p1, s, length)
        joints[0] = q0
        traj = Trajectory(times, joints)
        ratio = limit_ratio(traj, limits)
        if ratio <= 1.0 + LIMIT_TOLERANCE:
            ensure_safe(model, traj)
            return traj
        duration = times[-1] * max(1.02, math.sqrt(ratio) * 1.01)
    raise Rejected("singularity", "the straight line needs joint speeds the arm cannot make "
                                  "(it passes too close to a singularity)")


def _goal_vector(goal_tip: Any, p0: np.ndarray) -> np.ndarray:
    if isinstance(goal_tip, kinematics.Tip):
        return np.array([goal_tip.x, goal_tip.y, goal_tip.z, goal_tip.pitch, goal_tip.roll])
    values = [float(v) for v in goal_tip]
    if not 3 <= len(values) <= 5:
        raise ValueError("goal_tip needs x, y, z and optionally pitch and roll")
    return np.concatenate([values, p0[len(values):]])


def _inverse_min_jerk(u: np.ndarray) -> np.ndarray:
    """tau with min_jerk(tau) = u (bisection, vectorized: the profile is monotone)."""
    lo, hi = np.zeros_like(u), np.ones_like(u)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        below = min_jerk(mid) < u
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _solve_line(model: ArmModel, q0: np.ndarray, p0: np.ndarray, p1: np.ndarray, s: np.ndarray,
                length: float, check_jumps: bool = False) -> np.ndarray:
    """IK at fractions ``s`` of the line; raise ``Rejected`` at the first point that fails.

    ``check_jumps`` (on the fine planning grid) refuses lines whose IK solution flips branch, which happens
    when the line passes over the base axis: the base would have to spin half a turn in an instant.
    """
    p = p0 + s[:, None] * (p1 - p0)
    q5, ok, code = kinematics.inverse_batch(model, p[:, :3], p[:, 3], p[:, 4], previous_base=float(q0[0]))
    if not np.all(ok):
        i = int(np.argmax(~ok))
        name = kinematics.CODE_NAMES[int(code[i])]
        x, y, z = p[i, :3]
        reason = _ik_reason(model, p[i])
        raise Rejected(name, f"the straight line leaves the workspace {s[i] * length:.0f} mm along, at "
                             f"({x:.0f}, {y:.0f}, {z:.0f}) mm: {reason}")
    q = np.column_stack((q5, np.full(len(s), q0[5])))
    jumps = np.max(np.abs(np.diff(q, axis=0)), axis=1) if len(s) > 1 else np.zeros(0)
    if check_jumps and np.any(jumps > _LINE_MAX_JUMP_DEG):
        i = int(np.argmax(jumps > _LINE_MAX_JUMP_DEG))
        raise Rejected("singularity", f"the straight line passes too close to the base axis "
                                      f"{s[i] * length:.0f} mm along (the base would have to spin)")
    return q


def _ik_reason(model: ArmModel, p: np.ndarray) -> str:
    try:
        kinematics.inverse(model, *p[:5])
    except Rejected as err:
        return err.message
    return "no solution"  # pragma: no cover - the batch and scalar solvers agree


# --------------------------------------------------------------------------------------------------------
# Checks


def _require_vector(q: np.ndarray, what: str) -> None:
    if q.shape != (len(JOINTS),) or not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be {len(JOINTS)} finite joint angles, got {q!r}")


def ensure_safe(model: ArmModel, traj: Trajectory) -> None:
    """Raise ``Rejected`` unless ``safety.first_unsafe`` lets the whole trajectory go: every sample within
    the joint limits and above the table, or, from an unsafe start, only ever getting out of it.

    The first unsafe sample is explained by ``check_joints`` (the same words the pose editor and IK use).
    An unsafe goal is named first: how far the goal itself is outside says what to change, a sample part
    of the way there does not.
    """
    i = safety.first_unsafe(model, traj.joints)
    if i is None:
        return
    if not safety.check_joints_batch(model, traj.joints[-1:])[0]:
        i = len(traj) - 1
    problems = safety.check_joints(model, traj.joints[i]) or ["unsafe pose"]
    code = "below_table" if any("below the table" in p for p in problems) else "joint_limit"
    where = "the goal" if i == len(traj) - 1 else f"{100.0 * i / max(1, len(traj) - 1):.0f} % of the way"
    raise Rejected(code, f"{problems[0]} at {where}")


def finite_differences(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Sample velocities (N-1, 6) and accelerations (N, 6), with the arm at rest before and after."""
    q = traj.joints
    dt = traj.dt
    padded = np.vstack((q[:1], q, q[-1:]))
    vel = np.diff(q, axis=0) / dt
    acc = (padded[2:] - 2.0 * padded[1:-1] + padded[:-2]) / (dt * dt)
    return vel, acc


def limit_ratio(traj: Trajectory, limits: MotionLimits) -> float:
    """Largest (sample speed / speed limit, sample accel / accel limit) over all joints; <= 1 is legal."""
    if len(traj) < 2:
        return 0.0
    vel, acc = finite_differences(traj)
    return float(max(np.max(np.abs(vel) / limits.speed), np.max(np.abs(acc) / limits.accel)))


def check_trajectory(model: ArmModel, limits: MotionLimits, traj: Trajectory) -> list[str]:
    """Every reason the trajectory must not be sent (empty when it is fine): the test oracle and the
    planner's last look before a plan leaves the pure core."""
    problems: list[str] = []
    try:
        ensure_safe(model, traj)
    except Rejected as err:
        problems.append(err.message)
    if len(traj) > 1:
        vel, acc = finite_differences(traj)
        tol = 1.0 + LIMIT_TOLERANCE
        for j, name in enumerate(JOINTS):
            v = float(np.max(np.abs(vel[:, j])))
            a = float(np.max(np.abs(acc[:, j])))
            if v > limits.speed[j] * tol + LIMIT_TOLERANCE:
                problems.append(f"{name} speed {v:.1f} deg/s exceeds {limits.speed[j]:.1f} deg/s")
            if a > limits.accel[j] * tol + LIMIT_TOLERANCE:
                problems.append(f"{name} acceleration {a:.1f} deg/s^2 exceeds {limits.accel[j]:.1f} deg/s^2")
    return problems
