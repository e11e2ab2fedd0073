"""The engine reads a typed Config: defaults without one, the [actions] spots, and a light recognizer child."""

from __future__ import annotations

import subprocess
import sys

import pytest

from console.config import Config, ConfigError, default_config_text, parse_config
from console.engine import Engine


def test_an_engine_without_a_config_uses_the_defaults_not_the_users_file(tmp_path, monkeypatch) -> None:
    user = tmp_path / "config.toml"
    user.write_text('[voice]\nlisten = "push_to_talk"\n')
    monkeypatch.setenv("ARMCONSOLE_CONFIG", str(user))  # a user's file that Engine() must not read
    engine = Engine()
    assert engine.config == Config()
    assert engine.listen_mode == "on"  # the config's [voice] listen default
    assert Engine(Config(), listen="off").listen_mode == "off"


def test_actions_spots_are_configurable_and_checked() -> None:
    config = parse_config("[actions]\npick_xyz = [160, 60, 25]\n")
    assert config.actions.pick_xyz == [160.0, 60.0, 25.0]
    assert config.actions.place_xyz == Config().actions.place_xyz
    with pytest.raises(ConfigError, match=r"\[actions\] pick_xyz: expected three numbers"):
        parse_config("[actions]\npick_xyz = [1, 2]\n")
    assert "[actions]" in default_config_text()
    assert parse_config(default_config_text()) == Config()


def test_the_recognizer_child_does_not_load_the_whole_engine() -> None:
    code = ("import sys, console.voice.recognizer_process;"
            "print(','.join(m for m in ('console.engine.core', 'console.link.serial_link', 'console.arm.planner')"
            " if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""
