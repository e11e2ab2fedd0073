"""The config file: defaults, locations, precise errors for every kind of mistake, the default file."""

from __future__ import annotations

import subprocess
import sys

import pytest

from console.config import Config, config_path, default_config_text, load_config, parse_config
from console.errors import ConfigError


def test_default_file_loads_back_to_the_defaults():
    assert parse_config(default_config_text()) == Config()


def test_missing_default_file_means_defaults(tmp_path, monkeypatch):
    monkeypatch.delenv("ARMCONSOLE_CONFIG", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert config_path() == tmp_path / "armconsole" / "config.toml"
    assert load_config() == Config()


def test_env_variable_and_flag_choose_the_file(tmp_path, monkeypatch):
    env_file = tmp_path / "env.toml"
    env_file.write_text("[link]\nbaud = 9600\n")
    flag_file = tmp_path / "flag.toml"
    flag_file.write_text("[link]\nbaud = 38400\n")
    monkeypatch.setenv("ARMCONSOLE_CONFIG", str(env_file))
    assert load_config().link.baud == 9600
    assert load_config(flag_file).link.baud == 38400


def test_a_named_file_that_does_not_exist_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.toml")


def test_partial_joint_tables_merge_with_the_defaults():
    config = parse_config("[joints.shoulder]\nmax_deg = 150\n[servo.gripper]\ndirection = -1\n")
    assert config.joints["shoulder"].max_deg == 150.0
    assert config.joints["shoulder"].min_deg == 5.0
    model = config.arm_model()
    assert model.joint("shoulder").max_deg == 150.0 and model.joint("gripper").servo.direction == -1


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[link\nport = 1", "invalid TOML"),
        ("[lnk]\nport = ''", "unknown section [lnk]"),
        ("[link]\nbuad = 9600", "unknown key 'buad' in [link]"),
        ("[link]\nbaud = '9600'", "[link] baud: expected a whole number, got a string"),
        ("[link]\nbaud = 1234", "[link] baud: expected one of 9600"),
        ("[arm]\nl1 = -3", "[arm] l1: expected a value from 1 to 1000, got -3"),
        ("[joints.knee]\nmin_deg = 0", "unknown joint [joints.knee]"),
        ("[joints.base]\nmin_deg = 50\nmax_deg = 40", "min_deg (50) must be below max_deg (40)"),
        ("[joints.base]\nhome_deg = 89", "[joints.base] home_deg: expected a value from -85 to 85"),
        ("[joints.gripper]\nchannel = 4", "each of channels 0-5 must be used exactly once"),
        ("[motion.max_speed_deg_s]\nbase = 500", "max_speed_deg_s.base: expected a value from 1 to 286"),
        ("[voice]\nlisten = 'maybe'", "[voice] listen: expected one of \"on\", \"off\", \"push_to_talk\""),
        ("[speech]\nenabled = 1", "[speech] enabled: expected a string, got a whole number"),
        ("link = 3", "[link] must be a table"),
    ],
)
def test_every_mistake_names_the_key_and_what_is_expected(tmp_path, text, expected):
    path = tmp_path / "config.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}: ")
    assert expected in str(err.value)


def test_cli_reports_a_bad_config_without_a_traceback(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[link]\nbaud = 'fast'\n")
    run = subprocess.run([sys.executable, "-m", "console", "--config", str(path), "config", "--check"],
                         capture_output=True, text=True)
    assert run.returncode == 1
    assert "Traceback" not in run.stderr
    assert f"{path}: [link] baud: expected a whole number" in run.stderr


def test_cli_prints_a_default_file_that_checks_clean(tmp_path):
    out = subprocess.run([sys.executable, "-m", "console", "config", "--print-default"], capture_output=True,
                         text=True, check=True).stdout
    assert out.startswith("# armconsole configuration")
    path = tmp_path / "config.toml"
    path.write_text(out)
    check = subprocess.run([sys.executable, "-m", "console", "--config", str(path), "config", "--check"],
                           capture_output=True, text=True)
    assert check.returncode == 0 and "ok" in check.stdout
