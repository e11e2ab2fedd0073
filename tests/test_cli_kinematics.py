"""`armconsole ik` / `fk` as scripts use them: JSON keys, exit status, negative arguments, config."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

JOINT_NAMES = ["base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper"]


def armconsole(*args: str, env_config: str | None = None) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "console"]
    if env_config:
        cmd += ["--config", env_config]
    return subprocess.run([*cmd, *args], capture_output=True, text=True)


def test_ik_json_has_the_agreed_keys_and_fk_closes_the_loop():
    run = armconsole("ik", "180", "-60", "90", "--pitch", "-30", "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert list(out["joints"]) == JOINT_NAMES and list(out["pulses_us"]) == JOINT_NAMES
    assert all(isinstance(v, int) for v in out["pulses_us"].values())
    assert out["tip"] == pytest.approx({"x": 180.0, "y": -60.0, "z": 90.0, "pitch": -30.0}, abs=1e-5)
    j = out["joints"]
    back = armconsole("fk", *(str(j[n]) for n in JOINT_NAMES[:5]), "--json")
    assert json.loads(back.stdout)["tip"] == pytest.approx(out["tip"], abs=1e-4)


def test_rejected_target_exits_2_with_the_reason():
    run = armconsole("ik", "0", "0", "-50", "--json")
    assert run.returncode == 2
    assert json.loads(run.stdout)["error"].startswith("fingertip would be 60.0 mm below")
    assert "below the table" in run.stderr


def test_human_output_lists_every_joint():
    run = armconsole("ik", "200", "0", "120")
    assert run.returncode == 0
    for name in JOINT_NAMES:
        assert name in run.stdout


def test_calibration_from_the_config_changes_the_pulses(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[servo.base]\ncenter_us = 1400\n")
    run = armconsole("fk", "0", "90", "-90", "0", "0", "--json", env_config=str(path))
    assert json.loads(run.stdout)["pulses_us"]["base"] == 1400


def test_fk_warns_about_a_pose_outside_the_limits():
    run = armconsole("fk", "0", "90", "30", "0", "0", "--json")
    assert "elbow 30.0 deg exceeds its limit" in json.loads(run.stdout)["warnings"][0]
