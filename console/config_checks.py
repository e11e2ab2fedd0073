"""The rules between config keys, which per-key validation cannot see, as one list that everyone runs.

Why one list: ``armconsole config --check`` must say everything ``run`` would refuse, and an "ok" from it
that ``run`` then contradicts is worse than no check at all. So both run these same functions: every
command loading the config runs the ``load`` checks (without them the arm model itself would be wrong),
``run`` also the ``run`` ones (what the console needs: the gripper's angles, the watchdog, the keys), and
``config --check`` every check, printing one line per check, including the ``check`` ones that ``run``
handles its own way (a broken pose file is moved aside and the console goes on).

A check returns its problems, each one line that names the key and the fix, without the file name (the
caller puts the config path in front).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from console import keys
from console.arm import poses, safety, servo
from console.arm.model import JOINTS
from console.errors import ConfigError

if TYPE_CHECKING:  # the config imports this module: no import of it at run time
    from console.config import Config

#: The watchdog must outlast this many heartbeat periods: a heartbeat late by one period (a busy machine,
#: a retry) must not trip it, or the arm holds at random while the console thinks it is fine.
WATCHDOG_HEARTBEATS = 3

#: The servo pulse range every channel must stay in (the SSC-32's and the firmware's limits).
PULSE_RANGE_US = (500, 2500)

LEVELS = ("load", "run", "check")


@dataclass(frozen=True)
class Check:
    """One rule. ``level``: who enforces it (``load``: every command, ``run``: the console, ``check``: only
    ``config --check`` reports it)."""

    name: str
    run: Callable[[Config], list[str]]
    level: str = "run"


@dataclass(frozen=True)
class CheckResult:
    check: Check
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def lines(self) -> list[str]:
        """What ``config --check`` prints for this check: ``ok  name``, or ``FAIL  name`` and each problem."""
        if self.ok:
            return [f"ok    {self.check.name}"]
        return [f"FAIL  {self.check.name}"] + [f"        {problem}" for problem in self.problems]


# ---------------------------------------------------------------------------------------------- the checks


def channel_map(config: Config) -> list[str]:
    channels = [config.joints[j].channel for j in JOINTS]
    if sorted(channels) != list(range(len(JOINTS))):
        return [f"[joints.*] channel: each of channels 0-5 must be used exactly once, "
                f"got {dict(zip(JOINTS, channels))}"]
    return []


def _ordered(config: Config, table: str, low: str, high: str) -> list[str]:
    """Each joint's ``[table.joint] low`` must be below its ``high`` (limits in degrees, pulse windows in us)."""
    problems = []
    for name in JOINTS:
        section = getattr(config, table)[name]
        below, above = getattr(section, low), getattr(section, high)
        if below >= above:
            problems.append(f"[{table}.{name}] {low} ({below:g}) must be below {high} ({above:g})")
    return problems


def joint_limits(config: Config) -> list[str]:
    return _ordered(config, "joints", "min_deg", "max_deg")


def rest_poses_in_limits(config: Config) -> list[str]:
    problems = []
    for name in JOINTS:
        j = config.joints[name]
        if j.min_deg >= j.max_deg:
            continue  # joint_limits says it
        for key in ("home_deg", "park_deg"):
            angle = getattr(j, key)
            if not j.min_deg <= angle <= j.max_deg:
                problems.append(f"[joints.{name}] {key}: expected a value from {j.min_deg:g} to {j.max_deg:g} "
                                f"(the joint's limits), got {angle:g}")
    return problems


def pulse_windows(config: Config) -> list[str]:
    return _ordered(config, "servo", "min_us", "max_us")


def spots(config: Config) -> list[str]:
    problems = []
    for key in ("pick_xyz", "place_xyz"):
        spot = getattr(config.actions, key)
        if len(spot) != 3:
            problems.append(f"[actions] {key}: expected three numbers [x, y, z] in mm, got {spot}")
    return problems


def _shape_ok(config: Config) -> bool:
    """The arm model can be built and means something (the load checks pass)."""
    return not (channel_map(config) or joint_limits(config) or pulse_windows(config))


def rest_poses_above_table(config: Config) -> list[str]:
    if not _shape_ok(config):
        return []
    model = config.arm_model()
    problems = []
    for pose, key in (("home", "home_deg"), ("park", "park_deg")):
        for problem in safety.table_violations(model, getattr(model, pose)):
            problems.append(f"[joints.*] {key}: in the {pose} pose the {problem}; change the shoulder, elbow "
                            f"or wrist {key}, or [arm] z_min")
    return problems


def servo_calibration(config: Config) -> list[str]:
    """The joint limits, through the calibration, must land inside the channel's pulse window: else the
    pulse is clamped and the servo stops short of an angle the console believes it reached."""
    low_us, high_us = PULSE_RANGE_US
    problems = []
    if joint_limits(config):
        return problems
    for spec in config.arm_model().joints:
        cal = spec.servo
        if not low_us <= cal.min_us < cal.max_us <= high_us:
            continue  # per-key validation and pulse_windows say it
        need = sorted(cal.center_us + cal.direction * cal.us_per_deg * (a - cal.center_deg)
                      for a in (spec.min_deg, spec.max_deg))
        if need[0] >= cal.min_us - 0.5 and need[1] <= cal.max_us + 0.5:
            continue
        reach = sorted(servo.pulse_to_angle(cal, us) for us in (cal.min_us, cal.max_us))
        problems.append(
            f"[servo.{spec.name}] the joint limits {spec.min_deg:g} to {spec.max_deg:g} deg need pulses "
            f"{need[0]:.0f} to {need[1]:.0f} us, outside min_us..max_us ({cal.min_us} to {cal.max_us} us), "
            f"which reach only {reach[0]:.1f} to {reach[1]:.1f} deg; narrow [joints.{spec.name}] "
            f"min_deg/max_deg or correct center_us, center_deg, us_per_deg")
    return problems


def gripper_angles(config: Config) -> list[str]:
    g = config.joints["gripper"]
    problems = []
    for key, what in (("gripper_open_deg", "open the gripper"), ("gripper_closed_deg", "close the gripper")):
        angle = getattr(config.arm, key)
        if not g.min_deg <= angle <= g.max_deg:
            problems.append(f"[arm] {key} ({angle:g}) is outside the gripper's limits {g.min_deg:g} to "
                            f"{g.max_deg:g} deg ([joints.gripper] min_deg/max_deg), so \"{what}\" would be "
                            f"refused; set it between them or widen the limits")
    return problems


def watchdog(config: Config) -> list[str]:
    link = config.link
    minimum = WATCHDOG_HEARTBEATS * link.heartbeat_ms
    if link.watchdog_ms == 0 or link.watchdog_ms >= minimum:
        return []
    return [f"[link] watchdog_ms ({link.watchdog_ms}) is shorter than {WATCHDOG_HEARTBEATS} heartbeats "
            f"(heartbeat_ms {link.heartbeat_ms}), so the firmware would hold the arm between heartbeats; set "
            f"it to at least {minimum}, or 0 to turn the watchdog off"]


def session_audio(config: Config) -> list[str]:
    session = config.session
    if session.record_audio and not session.record:
        return ["[session] record_audio = true needs record = true (the WAVs belong to a session log); set "
                "record = true, or record_audio = false"]
    return []


def key_bindings(config: Config) -> list[str]:
    return keys.keymap_problems(config.tui.keys)


def pose_file(config: Config) -> list[str]:
    """The pose file reads cleanly (read only: ``run`` would move a broken one aside, this says why)."""
    try:
        path = poses.default_path(config.poses.file or None)
    except RuntimeError as err:  # no home directory for $XDG_DATA_HOME's default
        return [f"[poses] file: cannot locate the pose file ({err}); set [poses] file or XDG_DATA_HOME"]
    try:
        text = path.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        return []  # not created yet: the first save creates it (and says so if it cannot)
    except IsADirectoryError:
        return [f"[poses] file: {path} is a directory, not a pose file; point [poses] file at a file"]
    except UnicodeDecodeError as err:
        return [f"[poses] file: {path}: not UTF-8 text ({err.reason} at byte {err.start}); save it as UTF-8"]
    except OSError as err:
        return [f"[poses] file: {path}: cannot read the pose file: {err.strerror or err}"]
    try:
        poses.parse(text, path)
    except poses.PoseFileError as err:
        return [f"[poses] file: {err}"]
    return []


CHECKS: tuple[Check, ...] = (
    Check("channel map: channels 0-5 each drive one joint", channel_map, "load"),
    Check("joint limits: min_deg below max_deg", joint_limits, "load"),
    Check("home and park poses: inside the joint limits", rest_poses_in_limits, "load"),
    Check("servo pulse windows: min_us below max_us", pulse_windows, "load"),
    Check("pick and place spots: three numbers each", spots, "load"),
    Check("home and park poses: every arm point above the table (z_min)", rest_poses_above_table),
    Check(f"servo calibration: the joint limits map inside min_us..max_us ({PULSE_RANGE_US[0]}-"
          f"{PULSE_RANGE_US[1]} us)", servo_calibration),
    Check("gripper: open and closed angles inside the gripper joint's limits", gripper_angles),
    Check(f"watchdog: off, or at least {WATCHDOG_HEARTBEATS} heartbeats long", watchdog),
    Check("key bindings: known ids, one binding per key, ctrl+c and f12 always e-stop", key_bindings),
    Check("session recording: audio only with a session log", session_audio),
    Check("pose file: reads cleanly", pose_file, "check"),
)


def run_checks(config: Config, level: str = "check") -> list[CheckResult]:
    """Run the checks up to ``level`` (``load`` < ``run`` < ``check``), in order."""
    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    wanted = LEVELS[: LEVELS.index(level) + 1]
    return [CheckResult(check, check.run(config)) for check in CHECKS if check.level in wanted]


def problems_of(results: list[CheckResult]) -> list[str]:
    return [problem for result in results for problem in result.problems]


def summary_error(where: str | os.PathLike[str] | Path, problems: list[str],
                  rest: str = "armconsole config --check lists them") -> ConfigError:
    """One line for the user: the first problem, and how many more there are (``rest``: where to see them)."""
    count = len(problems) - 1
    more = f" (and {count} more problem{'s' if count > 1 else ''}: {rest})" if count else ""
    return ConfigError(f"{where}: {problems[0]}{more}")


def require(config: Config, where: str, *, run: bool = False) -> None:
    """Raise a ``ConfigError`` for the first problem of the ``load`` checks (and the ``run`` ones)."""
    problems = problems_of(run_checks(config, "run" if run else "load"))
    if problems:
        raise summary_error(where, problems)
