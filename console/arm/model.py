"""The arm as data: link lengths, joints, limits, channel map and servo calibration.

Every number here is a default for a nominal Lynxmotion Lynx 6 (P. A. Vela's model, DESIGN.md section 3);
the user measures their own arm and overrides them in the config file. Nothing in this module computes
kinematics: it only describes the arm, so the IK, motion planner, pose editor and firmware limit table can
all agree on one description.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

#: Joint order used by every joint vector in the project (degrees, this order, 6 values).
JOINTS: tuple[str, ...] = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")

#: The five joints that position and orient the gripper (IK solves these; the gripper is separate).
ARM_JOINTS: tuple[str, ...] = JOINTS[:5]

FRAME_US = 20_000  # the servo PWM frame: 20 ms


@dataclass(frozen=True)
class ServoCalibration:
    """How one channel's pulse width relates to its joint angle.

    ``pulse = center_us + direction * us_per_deg * (angle - center_deg)``, clamped to [min_us, max_us].
    ``center_deg`` exists because a servo's mid-travel is rarely the joint's zero: the Lynx 6 shoulder is
    vertical (90 deg) at 1500 us, the elbow at right angles (-90 deg).
    """

    center_us: float = 1500.0
    us_per_deg: float = 10.0  # HS-422: ~650-2450 us for 180 deg
    direction: int = 1
    min_us: int = 600
    max_us: int = 2400
    center_deg: float = 0.0


@dataclass(frozen=True)
class JointSpec:
    """One joint: its name, its servo channel, its safe range and its resting angles (degrees)."""

    name: str
    channel: int
    min_deg: float
    max_deg: float
    home_deg: float
    park_deg: float
    servo: ServoCalibration = field(default_factory=ServoCalibration)

    def contains(self, angle_deg: float, tolerance: float = 1e-9) -> bool:
        return self.min_deg - tolerance <= angle_deg <= self.max_deg + tolerance


def _lynx6_joints() -> tuple[JointSpec, ...]:
    # Limits keep every HS-422 inside its ~650-2450 us travel at 10 us/deg, with the
    # servo centre where the Lynx 6 assembly puts it.
    return (
        JointSpec("base", 0, -85.0, 85.0, 0.0, 0.0, ServoCalibration(center_deg=0.0)),
        JointSpec("shoulder", 1, 5.0, 170.0, 90.0, 100.0, ServoCalibration(center_deg=90.0)),
        JointSpec("elbow", 2, -170.0, 0.0, -90.0, -150.0, ServoCalibration(center_deg=-90.0)),
        JointSpec("wrist", 3, -85.0, 85.0, 0.0, 50.0, ServoCalibration(center_deg=0.0)),
        # HS-81 micro servos: about the same us/deg, a little less travel.
        JointSpec("wrist_rotate", 4, -85.0, 85.0, 0.0, 0.0, ServoCalibration(center_deg=0.0)),
        JointSpec("gripper", 5, 0.0, 60.0, 30.0, 30.0, ServoCalibration(center_deg=30.0)),
    )


class ArmSectionLike(Protocol):
    """What ``ArmModel.from_config`` reads from the config's [arm] table."""

    d1: float
    l1: float
    l2: float
    l3: float
    z_min: float
    gripper_open_deg: float
    gripper_closed_deg: float


class JointSectionLike(Protocol):
    """What it reads from one [joints.<name>] table."""

    channel: int
    min_deg: float
    max_deg: float
    home_deg: float
    park_deg: float


class ServoSectionLike(Protocol):
    """What it reads from one [servo.<name>] table."""

    center_us: float
    center_deg: float
    us_per_deg: float
    direction: int
    min_us: int
    max_us: int


class ArmConfig(Protocol):
    """The parts of a config that describe the arm.

    Why a protocol: the arm model is the pure core and console.config builds on it (its defaults come
    from ``ArmModel.lynx6()``), so the model reads the config's sections by shape instead of importing it.
    """

    @property
    def arm(self) -> ArmSectionLike: ...

    @property
    def joints(self) -> Mapping[str, JointSectionLike]: ...

    @property
    def servo(self) -> Mapping[str, ServoSectionLike]: ...


@dataclass(frozen=True)
class ArmModel:
    """The whole arm. Lengths in mm; ``z_min`` is the lowest any arm point may go (the table plus a margin)."""

    d1: float = 69.85  # table to shoulder axis
    l1: float = 120.65  # humerus: shoulder to elbow
    l2: float = 127.0  # ulna: elbow to wrist
    l3: float = 107.95  # wrist to fingertip
    z_min: float = 10.0
    joints: tuple[JointSpec, ...] = field(default_factory=_lynx6_joints)
    gripper_open_deg: float = 55.0
    gripper_closed_deg: float = 5.0

    @classmethod
    def lynx6(cls) -> ArmModel:
        return cls()

    @classmethod
    def from_config(cls, config: ArmConfig) -> ArmModel:
        """Build the model the user described in their config file (defaults for what they left out)."""
        arm = config.arm
        joints = []
        for name in JOINTS:
            j = config.joints[name]
            s = config.servo[name]
            servo = ServoCalibration(
                center_us=s.center_us,
                us_per_deg=s.us_per_deg,
                direction=s.direction,
                min_us=s.min_us,
                max_us=s.max_us,
                center_deg=s.center_deg,
            )
            joints.append(JointSpec(name, j.channel, j.min_deg, j.max_deg, j.home_deg, j.park_deg, servo))
        return cls(
            d1=arm.d1,
            l1=arm.l1,
            l2=arm.l2,
            l3=arm.l3,
            z_min=arm.z_min,
            joints=tuple(joints),
            gripper_open_deg=arm.gripper_open_deg,
            gripper_closed_deg=arm.gripper_closed_deg,
        )

    def joint(self, name: str) -> JointSpec:
        for spec in self.joints:
            if spec.name == name:
                return spec
        raise KeyError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}")

    @property
    def home(self) -> tuple[float, ...]:
        return tuple(j.home_deg for j in self.joints)

    @property
    def park(self) -> tuple[float, ...]:
        return tuple(j.park_deg for j in self.joints)

    @property
    def min_deg(self) -> tuple[float, ...]:
        return tuple(j.min_deg for j in self.joints)

    @property
    def max_deg(self) -> tuple[float, ...]:
        return tuple(j.max_deg for j in self.joints)

    @property
    def gripper_opening(self) -> float:
        """+1 when a larger gripper angle is more open, else -1 (the config may mount the servo either way)."""
        return 1.0 if self.gripper_open_deg >= self.gripper_closed_deg else -1.0

    @property
    def reach(self) -> float:
        """Longest distance from the shoulder axis to the wrist point (the arm stretched)."""
        return self.l1 + self.l2
