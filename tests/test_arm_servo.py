"""Servo calibration: angle <-> pulse per channel, clamping, channel map, PWM duty."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.arm import safety, servo
from console.arm.model import JOINTS, ArmModel, ServoCalibration

MODEL = ArmModel.lynx6()


def test_centre_angle_gives_the_centre_pulse_and_direction_flips_the_slope():
    cal = ServoCalibration(center_us=1450, us_per_deg=10.0, center_deg=90.0)
    assert servo.angle_to_pulse(cal, 90.0) == 1450
    assert servo.angle_to_pulse(cal, 100.0) == 1550
    flipped = dataclasses.replace(cal, direction=-1)
    assert servo.angle_to_pulse(flipped, 100.0) == 1350


def test_pulses_are_clamped_to_the_channel_window():
    cal = ServoCalibration(min_us=900, max_us=2100)
    assert servo.angle_to_pulse(cal, 90.0) == 2100
    assert servo.angle_to_pulse(cal, -90.0) == 900


@given(st.floats(-80, 80))
def test_pulse_to_angle_inverts_angle_to_pulse_within_half_a_microsecond(angle):
    cal = ServoCalibration(us_per_deg=9.5, direction=-1, center_deg=10.0)
    pulse = servo.angle_to_pulse(cal, angle)
    assert abs(servo.pulse_to_angle(cal, pulse) - angle) <= 0.5 / 9.5 + 1e-9


def test_home_is_all_centre_pulses_on_the_lynx6_defaults():
    assert servo.joints_to_pulses(MODEL, MODEL.home) == [1500] * 6


def test_channel_map_puts_each_joint_on_its_own_channel():
    swapped = dataclasses.replace(
        MODEL,
        joints=tuple(
            dataclasses.replace(j, channel={"wrist_rotate": 5, "gripper": 4}.get(j.name, j.channel))
            for j in MODEL.joints
        ),
    )
    joints = [0.0, 90.0, -90.0, 0.0, 20.0, 50.0]
    by_channel = servo.joints_to_pulses(swapped, joints)
    assert by_channel[5] == 1700  # wrist rotate +20 deg now on channel 5
    assert by_channel[4] == 1700  # gripper 50 deg (centre 30) on channel 4
    by_joint = servo.pulses_by_joint(swapped, by_channel)
    assert by_joint == {"base": 1500, "shoulder": 1500, "elbow": 1500, "wrist": 1500, "wrist_rotate": 1700,
                        "gripper": 1700}
    assert servo.pulses_by_channel(swapped, by_joint) == by_channel


def test_every_joint_limit_maps_inside_its_servo_window():
    # The defaults must not rely on clamping: the limit angles themselves are within the servo's travel.
    for spec in MODEL.joints:
        for angle in (spec.min_deg, spec.max_deg):
            raw = spec.servo.center_us + spec.servo.us_per_deg * (angle - spec.servo.center_deg)
            assert spec.servo.min_us <= raw <= spec.servo.max_us, spec.name


def test_pwm_duty_of_a_20ms_frame():
    assert servo.pwm_duty(1500) == pytest.approx(0.075)
    with pytest.raises(ValueError):
        servo.pwm_duty(25000)


def test_wrong_joint_count_is_an_error_not_a_guess():
    with pytest.raises(ValueError):
        servo.joints_to_pulses(MODEL, [0.0] * 5)


def test_safety_reports_limits_and_the_table():
    assert safety.check_joints(MODEL, MODEL.home) == []
    assert safety.check_joints(MODEL, MODEL.park) == []
    too_far = list(MODEL.home)
    too_far[JOINTS.index("elbow")] = 10.0
    assert safety.check_joints(MODEL, too_far) == ["elbow 10.0 deg exceeds its limit 0.0 deg by 10.0 deg"]
    into_table = [0.0, 10.0, -60.0, -60.0, 0.0, 30.0]
    assert any("below the table" in p for p in safety.check_joints(MODEL, into_table))
    import numpy as np

    mask = safety.check_joints_batch(MODEL, np.array([MODEL.home, too_far, into_table]))
    assert mask.tolist() == [True, False, False]
