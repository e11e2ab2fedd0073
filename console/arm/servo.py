"""Joint angle <-> servo pulse width, per channel, and the 20 ms PWM frame.

The calibration (centre, us/deg, direction, centre angle, min/max) differs for every servo and every arm
(DESIGN.md section 3: the HS-422 needs about 650-2450 us for its 180 degrees, so the classic 1.0-2.0 ms
window would use only half its travel). Pulses are clamped to the channel's own window here, and the
firmware clamps again, so no value the console computes can drive a servo into its end stop.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from console.arm.model import FRAME_US, JOINTS, ArmModel, ServoCalibration


def angle_to_pulse(cal: ServoCalibration, angle_deg: float) -> int:
    """Pulse width in whole microseconds for a joint angle, clamped to the channel's window."""
    pulse = cal.center_us + cal.direction * cal.us_per_deg * (angle_deg - cal.center_deg)
    return int(min(max(round(pulse), cal.min_us), cal.max_us))


def pulse_to_angle(cal: ServoCalibration, pulse_us: float) -> float:
    """The joint angle a pulse width commands (no clamping: it reports what the servo would do)."""
    return cal.center_deg + (pulse_us - cal.center_us) / (cal.direction * cal.us_per_deg)


def joints_to_pulses(model: ArmModel, joints: Sequence[float]) -> list[int]:
    """Six joint angles (JOINTS order) -> six pulse widths indexed by servo channel (what goes on the wire)."""
    if len(joints) != len(JOINTS):
        raise ValueError(f"expected {len(JOINTS)} joint angles, got {len(joints)}")
    pulses = [0] * len(JOINTS)
    for spec, angle in zip(model.joints, joints):
        pulses[spec.channel] = angle_to_pulse(spec.servo, float(angle))
    return pulses


def pulses_to_joints(model: ArmModel, pulses_by_channel: Sequence[int]) -> list[float]:
    """Inverse of ``joints_to_pulses`` (to the microsecond): what angles a set of wire pulses means."""
    return [pulse_to_angle(spec.servo, pulses_by_channel[spec.channel]) for spec in model.joints]


def pulses_by_joint(model: ArmModel, pulses_by_channel: Sequence[int]) -> dict[str, int]:
    """Channel-indexed pulses -> ``{joint name: pulse}``, the form shown to people and in JSON."""
    return {spec.name: int(pulses_by_channel[spec.channel]) for spec in model.joints}


def pulses_by_channel(model: ArmModel, by_joint: Mapping[str, int]) -> list[int]:
    pulses = [0] * len(JOINTS)
    for spec in model.joints:
        pulses[spec.channel] = int(by_joint[spec.name])
    return pulses


def pwm_duty(pulse_us: float, frame_us: int = FRAME_US) -> float:
    """Fraction of the 20 ms frame the output is high (1500 us -> 0.075)."""
    if not 0 <= pulse_us <= frame_us:
        raise ValueError(f"pulse {pulse_us} us does not fit in a {frame_us} us frame")
    return pulse_us / frame_us
