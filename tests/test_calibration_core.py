"""The calibration arithmetic (console/arm/calibration.py) and saving into the user's config file
(console/calibration_store.py): the fit, the limits with their margin, the refusals, comments kept."""

from __future__ import annotations

import datetime as dt
import subprocess
import sys

import pytest

from console.arm.calibration import (MARGIN_DEG, CalibrationDraft, CalibrationError, board_windows, check_pulse,
                                     fit, limits_from_end_stops, references, slow_near)
from console.arm.model import JOINTS, ArmModel
from console.arm.pulse_jog import PulseTracker
from console.calibration_store import calibrated_text, save_calibration
from console.config import load_config
from tests.helpers import REPO


def test_two_references_give_centre_gain_and_direction():
    shoulder = references("shoulder")  # 90 (vertical), 0 (horizontal)
    # a reversed servo, 9 us/deg, vertical at 1437 us
    result = fit(shoulder[0], 1437, shoulder[1], 1437 + 810, center_deg=90.0)
    assert result.direction == -1 and result.us_per_deg == pytest.approx(9.0)
    assert result.center_us == pytest.approx(1437.0)
    base = references("base")
    result = fit(base[0], 1534, base[1], 1534 - 900, center_deg=0.0)
    assert (result.center_us, result.us_per_deg, result.direction) == (1534.0, 10.0, -1)
    assert result.angle(result.pulse(37.5)) == pytest.approx(37.5)


def test_the_centre_is_extrapolated_to_the_joints_centre_angle():
    elbow = references("elbow")  # -90 and 0; the centre angle is -90 too, so take the gripper (open/closed)
    grip = references("gripper", ArmModel.lynx6())  # 55 open, 5 closed; centre_deg 30
    result = fit(grip[0], 1800, grip[1], 1300, center_deg=30.0)
    assert result.us_per_deg == pytest.approx(10.0) and result.direction == 1
    assert result.center_us == pytest.approx(1550.0)
    assert elbow[0].angle_deg == -90.0


@pytest.mark.parametrize("a, b, words", [
    (1500, 1540, "only 40 us apart"),  # too close together
    (1500, 1500 + 90 * 30, "outside 500-2500"),
    (1000, 1000 + 90 * 2, "not a hobby servo"),  # 2 us/deg
    (499, 1400, "outside 500-2500"),
])
def test_unusable_references_are_refused_with_a_reason(a, b, words):
    base = references("base")
    with pytest.raises(CalibrationError, match=words):
        fit(base[0], a, base[1], b, center_deg=0.0)


def test_end_stops_give_limits_a_margin_inside():
    result = fit(*references("base")[:1], 1500, references("base")[1], 2400, center_deg=0.0)  # 10 us/deg
    limits = limits_from_end_stops(result, 2450, 620)
    assert (limits.min_us, limits.max_us) == (620, 2450)
    assert limits.min_deg == pytest.approx(-88.0 + MARGIN_DEG)
    assert limits.max_deg == pytest.approx(95.0 - MARGIN_DEG)
    with pytest.raises(CalibrationError, match="travel"):
        limits_from_end_stops(result, 1500, 1560)
    with pytest.raises(CalibrationError, match="500-2500"):
        limits_from_end_stops(result, 2600, 700)


def test_a_draft_becomes_a_joint_with_home_and_park_inside_its_limits():
    model = ArmModel.lynx6()
    draft = CalibrationDraft.start(model, "elbow")
    assert draft.default_pulse(0) == 1500 and draft.default_pulse(1) == 2400  # -90 and 0 by the defaults
    draft.confirm_reference(0, 1472)
    draft.confirm_reference(1, 1472 - 963)  # reversed, 10.7 us/deg
    draft.mark_end_stop(0, 600)
    draft.mark_end_stop(1, 2200)
    spec = draft.calibrated_spec()
    assert spec.servo.direction == -1 and spec.servo.center_us == pytest.approx(1472.0)
    assert (spec.servo.min_us, spec.servo.max_us) == (600, 2200)
    assert spec.min_deg <= spec.park_deg <= spec.max_deg and spec.min_deg <= spec.home_deg <= spec.max_deg
    low, high = draft.sweep_pulses()
    assert 600 < low < high < 2200
    windows = board_windows(model, [(500, 2500)] * 6, [spec])
    assert windows[2] == (600, 2200) and windows[0] == (500, 2500)
    with pytest.raises(CalibrationError):
        check_pulse(2501)
    assert slow_near(2380, [600, 2400]) and not slow_near(1500, [600, 2400])


def test_every_joint_has_two_named_references():
    for joint in JOINTS:
        first, second = references(joint)
        assert first.label and second.label and abs(first.angle_deg - second.angle_deg) >= 45


def test_the_pulse_tracker_moves_one_channel_slowly_inside_its_window():
    tracker = PulseTracker([1500, 1400, 0, 1300, 1500, 1500], 1, 2600, dt=0.02, speed_us_s=100.0)
    assert tracker.target == 2500  # never beyond 500-2500
    frames = 0
    while tracker.step():
        frames += 1
        assert tracker.pulses[0] == 1500 and tracker.pulses[2] == 0  # the others held (0 stays off)
    assert tracker.pulse == 2500
    assert frames * 0.02 >= (2500 - 1400) / 100.0  # no faster than the speed


CONFIG = """# my Lynx 6
[link]
port = "/dev/ttyUSB0"  # the FTDI cable

[servo.base]  # measured by hand last year
center_us = 1490.0  # roughly
us_per_deg = 10.0

[joints.base]
min_deg = -80.0  # the cable snags beyond
max_deg = 80.0
"""


def calibrated_base():
    model = ArmModel.lynx6()
    draft = CalibrationDraft.start(model, "base")
    draft.confirm_reference(0, 1534)
    draft.confirm_reference(1, 1534 - 913)
    draft.mark_end_stop(0, 2400)
    draft.mark_end_stop(1, 660)
    return draft.calibrated_spec()


def test_saving_keeps_comments_and_other_keys_and_makes_a_backup(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text(CONFIG)
    saved = save_calibration(path, [calibrated_base()], now=dt.datetime(2026, 1, 2, 3, 4, 5))
    assert saved.backup == tmp_path / "config.toml.bak-20260102-030405"
    assert saved.backup.read_text() == CONFIG
    text = path.read_text()
    for comment in ("# my Lynx 6", "# the FTDI cable", "# measured by hand last year", "# roughly",
                    "# the cable snags beyond"):
        assert comment in text
    config = load_config(path)
    assert config.link.port == "/dev/ttyUSB0"
    assert config.servo["base"].direction == -1 and config.servo["base"].center_us == pytest.approx(1534.0)
    assert (config.servo["base"].min_us, config.servo["base"].max_us) == (660, 2400)
    assert config.joints["base"].max_deg < 85
    again = save_calibration(path, [calibrated_base()], now=dt.datetime(2026, 1, 2, 3, 4, 5))
    assert again.backup.name == "config.toml.bak-20260102-030405-2"
    check = subprocess.run([sys.executable, "-m", "console", "--config", str(path), "config", "--check"],
                           capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0, check.stdout + check.stderr


def test_a_calibration_that_would_fail_the_checks_writes_nothing(tmp_path):
    path = tmp_path / "config.toml"
    bad = CONFIG + "\n[joints.shoulder]\nhome_deg = 300.0\n"
    path.write_text(bad)
    with pytest.raises(CalibrationError, match="would not load"):
        save_calibration(path, [calibrated_base()])
    assert path.read_text() == bad and list(tmp_path.iterdir()) == [path]


def test_calibrated_text_adds_missing_tables():
    text = calibrated_text("", [calibrated_base()])
    assert "[servo.base]" in text and "[joints.base]" in text


def test_calibrate_print_shows_both_units(tmp_path):
    path = tmp_path / "config.toml"
    save_calibration(path, [calibrated_base()])
    out = subprocess.run([sys.executable, "-m", "console", "--config", str(path), "calibrate", "--joint", "base",
                          "--print"], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert "center_us = 1534" in out.stdout and "direction = -1" in out.stdout
    assert " deg = " in out.stdout and "us = " in out.stdout
