"""Guided servo calibration, the arithmetic: two confirmed reference pulses and two end stops per joint.

Pure (no I/O): the TUI's calibration screen (console/tui/screens/calibration.py) collects pulses from the
operator and this module turns them into the config's ``[servo.<joint>]`` and ``[joints.<joint>]`` values.

Why two references: a hobby servo is linear enough over its travel (HS-422: 8-11 us/deg), so two pulses at
two known angles give its gain, its direction (which way a longer pulse turns the joint) and, extrapolated
to the joint's ``center_deg``, its ``center_us``. The references are the joint's natural marks, 90 degrees
apart where the arm allows (a person lines a horn up with a mark to about a degree: 90 degrees apart that is
about 1 % of gain), named and drawn by the screen.

Why a margin: the operator marks the *last safe pulse* before each mechanical end stop; the board never goes
beyond it (its EEPROM limits are those pulses), and the console's angle limits stay ``MARGIN_DEG`` inside
them, so a planned motion never leans on the end of travel even with a degree of overshoot under load.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from console.arm.model import JOINTS, ArmModel, JointSpec, ServoCalibration
from console.arm.servo import pulse_to_angle

#: The absolute pulse window of every channel (the firmware's compiled bounds): nothing outside, ever.
PULSE_MIN_US = 500
PULSE_MAX_US = 2500
#: Two references closer than this cannot give a trustworthy gain (a 1 us error is over 1 % of it).
MIN_REFERENCE_SPAN_US = 100
#: The console's angle limits stay this far inside the marked end stops (degrees; see the docstring).
MARGIN_DEG = 3.0
#: End stops closer together than this leave no usable travel (after the margins).
MIN_TRAVEL_DEG = 10.0
#: Plausible HS-422 / HS-81 gains; outside them the references were probably confirmed at wrong marks.
PLAUSIBLE_US_PER_DEG = (5.0, 20.0)


class CalibrationError(ValueError):
    """A calibration value that must not be used, with a sentence saying what to do instead."""


@dataclass(frozen=True)
class Reference:
    """A position the operator brings the joint to: its angle (joint convention) and how to recognise it."""

    angle_deg: float
    label: str
    hint: str


def references(joint: str, model: ArmModel | None = None) -> tuple[Reference, Reference]:
    """The two reference positions of ``joint`` (the gripper's come from the model's open/closed angles)."""
    model = model or ArmModel.lynx6()
    if joint == "gripper":
        return (Reference(model.gripper_open_deg, "fully open", "open the jaws as far as they go"),
                Reference(model.gripper_closed_deg, "touching closed", "the jaw tips just touch, no squeeze"))
    table = {
        "base": (Reference(0.0, "pointing along +x", "the arm points straight ahead, along +x"),
                 Reference(90.0, "pointing along +y", "turned a quarter turn counter-clockwise, along +y")),
        "shoulder": (Reference(90.0, "humerus vertical", "the upper arm stands straight up"),
                     Reference(0.0, "humerus horizontal", "the upper arm points forward, level with the table")),
        "elbow": (Reference(-90.0, "right angle", "the forearm at a right angle to the upper arm"),
                  Reference(0.0, "in line", "the forearm straight on from the upper arm")),
        "wrist": (Reference(0.0, "in line", "the hand straight on from the forearm"),
                  Reference(90.0, "bent up 90 deg", "the hand at a right angle to the forearm, bent up")),
        "wrist_rotate": (Reference(0.0, "jaws level", "the jaws open sideways, parallel to the table"),
                         Reference(90.0, "jaws vertical", "a quarter turn counter-clockwise, jaws one above the other")),
    }
    if joint not in table:
        raise CalibrationError(f"unknown joint {joint!r}; joints are {', '.join(JOINTS)}")
    return table[joint]


def check_pulse(pulse_us: float) -> int:
    """A raw pulse the calibration may send: whole microseconds inside 500-2500 us, else CalibrationError."""
    value = int(round(pulse_us))
    if not PULSE_MIN_US <= value <= PULSE_MAX_US:
        raise CalibrationError(f"{value} us is outside {PULSE_MIN_US}-{PULSE_MAX_US} us: no servo pulse goes there")
    return value


def clamp_pulse(pulse_us: float, low: int = PULSE_MIN_US, high: int = PULSE_MAX_US) -> int:
    """``pulse_us`` moved into [low, high] (and always into 500-2500 us)."""
    low, high = max(PULSE_MIN_US, int(low)), min(PULSE_MAX_US, int(high))
    return int(min(max(round(pulse_us), low), high))


@dataclass(frozen=True)
class ServoFit:
    """A servo's calibration as computed from two references (the config's ``[servo.<joint>]`` terms)."""

    center_us: float
    us_per_deg: float
    direction: int
    center_deg: float

    def pulse(self, angle_deg: float) -> float:
        return self.center_us + self.direction * self.us_per_deg * (angle_deg - self.center_deg)

    def angle(self, pulse_us: float) -> float:
        return self.center_deg + (pulse_us - self.center_us) / (self.direction * self.us_per_deg)


def fit(first: Reference, first_us: int, second: Reference, second_us: int, center_deg: float) -> ServoFit:
    """The servo line through two confirmed references, with its ``center_us`` at ``center_deg``.

    Raises CalibrationError for pulses outside 500-2500 us, references too close together (in angle or in
    pulse) and a gain no hobby servo has (a reference confirmed at the wrong mark).
    """
    a_us, b_us = check_pulse(first_us), check_pulse(second_us)
    span_deg = second.angle_deg - first.angle_deg
    if abs(span_deg) < 1.0:
        raise CalibrationError(f"the references '{first.label}' and '{second.label}' are the same angle")
    span_us = b_us - a_us
    if abs(span_us) < MIN_REFERENCE_SPAN_US:
        raise CalibrationError(
            f"the two references are only {abs(span_us)} us apart ({a_us} and {b_us} us) for "
            f"{abs(span_deg):g} deg: at least {MIN_REFERENCE_SPAN_US} us are needed; move the joint to each "
            f"mark again and confirm it there")
    slope = span_us / span_deg  # us per degree, signed
    gain = abs(slope)
    low, high = PLAUSIBLE_US_PER_DEG
    if not low <= gain <= high:
        raise CalibrationError(
            f"{gain:.2f} us/deg is not a hobby servo's gain ({low:g}-{high:g}): the references were probably "
            f"confirmed at the wrong marks; confirm '{first.label}' and '{second.label}' again")
    center = a_us + slope * (center_deg - first.angle_deg)
    return ServoFit(center_us=round(center, 1), us_per_deg=round(gain, 4), direction=1 if slope > 0 else -1,
                    center_deg=float(center_deg))


@dataclass(frozen=True)
class JointLimits:
    """Where the console may command a joint: angles (with the margin) and the pulse window (the end stops)."""

    min_deg: float
    max_deg: float
    min_us: int
    max_us: int


def limits_from_end_stops(servo_fit: ServoFit, stop_a_us: int, stop_b_us: int,
                          margin_deg: float = MARGIN_DEG) -> JointLimits:
    """The pulse window between the two marked end stops, and the angle limits ``margin_deg`` inside them."""
    low_us, high_us = sorted((check_pulse(stop_a_us), check_pulse(stop_b_us)))
    ends = sorted((servo_fit.angle(low_us), servo_fit.angle(high_us)))
    min_deg, max_deg = ends[0] + margin_deg, ends[1] - margin_deg
    if max_deg - min_deg < MIN_TRAVEL_DEG:
        raise CalibrationError(
            f"the end stops ({low_us} and {high_us} us) leave {max(0.0, max_deg - min_deg):.1f} deg of travel "
            f"after the {margin_deg:g} deg margins: mark each end again, as far as it safely goes")
    return JointLimits(round(min_deg, 1), round(max_deg, 1), low_us, high_us)


def slow_near(pulse_us: float, limits: Sequence[float], zone_us: float = 60.0) -> bool:
    """True when ``pulse_us`` is within ``zone_us`` of either previous limit: the screen's steps get small."""
    return any(abs(pulse_us - limit) <= zone_us for limit in limits)


@dataclass
class CalibrationDraft:
    """One joint's calibration in progress: the confirmed references, the marked end stops, the results.

    ``previous`` is the joint as the console knew it (what the screen shows next to the new values and what
    a cancel leaves in place).
    """

    joint: str
    previous: JointSpec
    refs: tuple[Reference, Reference]
    reference_us: list[int | None] = field(default_factory=lambda: [None, None])
    end_stop_us: list[int | None] = field(default_factory=lambda: [None, None])
    margin_deg: float = MARGIN_DEG

    @classmethod
    def start(cls, model: ArmModel, joint: str) -> CalibrationDraft:
        return cls(joint, model.joint(joint), references(joint, model))

    def confirm_reference(self, index: int, pulse_us: int) -> None:
        self.reference_us[index] = check_pulse(pulse_us)

    def mark_end_stop(self, index: int, pulse_us: int) -> None:
        self.end_stop_us[index] = check_pulse(pulse_us)

    @property
    def servo_fit(self) -> ServoFit | None:
        """The fit once both references are confirmed (CalibrationError when they cannot give one)."""
        a, b = self.reference_us
        if a is None or b is None:
            return None
        return fit(self.refs[0], a, self.refs[1], b, self.previous.servo.center_deg)

    @property
    def limits(self) -> JointLimits | None:
        servo_fit = self.servo_fit
        a, b = self.end_stop_us
        if servo_fit is None or a is None or b is None:
            return None
        return limits_from_end_stops(servo_fit, a, b, self.margin_deg)

    @property
    def complete(self) -> bool:
        return self.limits is not None

    def default_pulse(self, index: int) -> int:
        """Where the previous calibration puts reference ``index``: where the screen starts looking."""
        cal = self.previous.servo
        pulse = cal.center_us + cal.direction * cal.us_per_deg * (self.refs[index].angle_deg - cal.center_deg)
        return clamp_pulse(pulse)

    def calibrated_spec(self) -> JointSpec:
        """The joint with the new calibration and limits; home and park moved inside the limits if needed."""
        servo_fit, limits = self.servo_fit, self.limits
        if servo_fit is None or limits is None:
            raise CalibrationError(f"{self.joint}: confirm both references and mark both end stops first")
        servo = ServoCalibration(center_us=servo_fit.center_us, us_per_deg=servo_fit.us_per_deg,
                                 direction=servo_fit.direction, min_us=limits.min_us, max_us=limits.max_us,
                                 center_deg=servo_fit.center_deg)
        inside = (lambda a: round(min(max(a, limits.min_deg), limits.max_deg), 1))
        return replace(self.previous, min_deg=limits.min_deg, max_deg=limits.max_deg, servo=servo,
                       home_deg=inside(self.previous.home_deg), park_deg=inside(self.previous.park_deg))

    def sweep_pulses(self) -> tuple[int, int]:
        """The test pattern's two ends: the angle limits' pulses (inside the end stops by the margin)."""
        spec = self.calibrated_spec()
        ends = sorted(clamp_pulse(spec_pulse(spec, a), spec.servo.min_us, spec.servo.max_us)
                      for a in (spec.min_deg, spec.max_deg))
        return ends[0], ends[1]


def spec_pulse(spec: JointSpec, angle_deg: float) -> float:
    cal = spec.servo
    return cal.center_us + cal.direction * cal.us_per_deg * (angle_deg - cal.center_deg)


def servo_table(spec: JointSpec) -> dict[str, float | int]:
    """What ``[servo.<joint>]`` holds for a calibrated joint (the keys the config knows)."""
    cal = spec.servo
    return {"center_us": float(cal.center_us), "center_deg": float(cal.center_deg),
            "us_per_deg": float(cal.us_per_deg), "direction": int(cal.direction),
            "min_us": int(cal.min_us), "max_us": int(cal.max_us)}


def joint_table(spec: JointSpec) -> dict[str, float]:
    """What ``[joints.<joint>]`` gets from a calibration (the channel is left as the user wrote it)."""
    return {"min_deg": float(spec.min_deg), "max_deg": float(spec.max_deg),
            "home_deg": float(spec.home_deg), "park_deg": float(spec.park_deg)}


def board_windows(model: ArmModel, current: Sequence[Sequence[int]],
                  calibrated: Sequence[JointSpec]) -> list[tuple[int, int]]:
    """The six (min, max) pulse windows to store on the board: ``current`` (by channel) with each calibrated
    joint's channel set to its end stops. Only ever narrower than the compiled bounds (500-2500 us)."""
    windows = [(int(lo), int(hi)) for lo, hi in current]
    for spec in calibrated:
        windows[spec.channel] = (max(PULSE_MIN_US, spec.servo.min_us), min(PULSE_MAX_US, spec.servo.max_us))
    return windows


def describe(spec: JointSpec) -> list[str]:
    """``armconsole calibrate --print``: one joint's calibration with its limits in degrees and in us."""
    cal = spec.servo
    lo_us, hi_us = sorted(spec_pulse(spec, a) for a in (spec.min_deg, spec.max_deg))
    return [
        f"[servo.{spec.name}] channel {spec.channel}: center_us = {cal.center_us:g} at center_deg = "
        f"{cal.center_deg:g}, us_per_deg = {cal.us_per_deg:g}, direction = {cal.direction:+d}",
        f"  angle limits: {spec.min_deg:g} .. {spec.max_deg:g} deg = {lo_us:.0f} .. {hi_us:.0f} us",
        f"  pulse window: {cal.min_us} .. {cal.max_us} us = "
        + " .. ".join(f"{a:.1f}" for a in sorted((pulse_to_angle(cal, cal.min_us), pulse_to_angle(cal, cal.max_us))))
        + " deg",
        f"  home {spec.home_deg:g} deg, park {spec.park_deg:g} deg",
    ]
