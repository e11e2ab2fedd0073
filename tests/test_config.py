"""The config file: defaults, locations, precise errors for every kind of mistake, the default file."""

from __future__ import annotations

import re
import subprocess
import sys
from typing import get_type_hints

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


# ---------------------------------------------------------------------------------------------------------
# values that are the right kind but still wrong, and what surrounds the file


def _float_settings() -> list[tuple[str, str]]:
    config = Config()
    out = []
    for section in ("arm", "link", "voice", "motion"):
        hints = get_type_hints(type(getattr(config, section)))
        out += [(f"[{section}]", key) for key, kind in hints.items() if kind is float]
    hints = get_type_hints(type(config.servo["base"]))
    out += [("[servo.base]", key) for key, kind in hints.items() if kind is float]
    hints = get_type_hints(type(config.joints["base"]))
    out += [("[joints.base]", key) for key, kind in hints.items() if kind is float]
    assert len(out) > 15
    return out


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "+nan"])
@pytest.mark.parametrize(("table", "key"), _float_settings())
def test_no_number_setting_takes_nan_or_infinity(table, key, value):
    with pytest.raises(ConfigError, match=rf"{re.escape(table)} {key}: expected a finite number"):
        parse_config(f"{table}\n{key} = {value}\n")


def test_nesting_is_bounded_without_recursion():
    for depth in (4, 400, 100_000):
        text = "[voice]\ngrammar_files = " + "[" * depth + "]" * depth + "\n"
        with pytest.raises(ConfigError, match="nested"):
            parse_config(text)
    assert parse_config("[voice]\ngrammar_files = []\n").voice.grammar_files == []


def test_a_wrong_value_is_shown_short_and_on_one_line():
    with pytest.raises(ConfigError) as err:
        parse_config("[link]\nbaud = [" + ", ".join(["12345678"] * 500) + "]\n")
    assert len(str(err.value)) < 200 and str(err.value).endswith('...)')
    with pytest.raises(ConfigError) as err:
        parse_config('[voice]\ndevice = "mic\\nrm -rf /"\n')
    assert "expected text without control characters" in str(err.value)


def test_true_and_false_are_on_and_off_where_a_setting_is_a_switch():
    assert parse_config("[speech]\nenabled = true\n").speech.enabled == "on"
    assert parse_config("[voice]\nlisten = false\n").voice.listen == "off"
    with pytest.raises(ConfigError, match=r"\[link\] board: expected a string, got a boolean"):
        parse_config("[link]\nboard = true\n")  # no on/off among its choices


def test_os_errors_on_the_config_path_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="File name too long"):
        load_config(tmp_path / ("x" * 300))
    with pytest.raises(ConfigError, match="is a directory, not a config file"):
        load_config(tmp_path)
    (tmp_path / "bytes.toml").write_bytes(b"[link]\nport = '\xff'\n")
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_config(tmp_path / "bytes.toml")


# ---------------------------------------------------------------------------------------------------------
# the cross-checks: one list, run on load (the arm's shape), by `run` and by `config --check`


def test_the_defaults_pass_every_check():
    from console import config_checks

    results = config_checks.run_checks(Config(), "check")
    assert [r.check.name for r in results] == [c.name for c in config_checks.CHECKS]
    assert all(r.ok for r in results), [r.problems for r in results if not r.ok]


def test_load_checks_run_everywhere_run_checks_only_for_the_console():
    text = "[link]\nwatchdog_ms = 1\n"
    assert parse_config(text).link.watchdog_ms == 1  # `fk`, `listen` ... do not need the watchdog
    with pytest.raises(ConfigError, match=r"watchdog_ms \(1\) is shorter than 3 heartbeats"):
        parse_config(text, checks="run")
    with pytest.raises(ConfigError, match="channels 0-5"):
        parse_config("[joints.gripper]\nchannel = 4\n")  # a wrong channel map is wrong for everyone
    assert parse_config("[joints.gripper]\nchannel = 4\n", checks=None).joints["gripper"].channel == 4
