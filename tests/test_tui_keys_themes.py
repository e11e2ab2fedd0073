"""The TUI's own logic without a terminal: key map validation, themes, help, the jog deadman, the panels' bars."""

from __future__ import annotations

import pytest

from console.errors import ConfigError
from console.tui.jog import Deadman, JogSteps
from console.tui.keymap import ALL_KEYS, KEY_IDS, keymap_from_config
from console.tui.screens.help import help_markup
from console.tui.themes import THEMES_DIR, VARIABLE_DEFAULTS, discover_themes, load_theme
from console.tui.widgets.render import level_meter, limit_bar


def test_binding_ids_are_unique_and_every_one_has_a_key() -> None:
    ids = [spec.id for spec in ALL_KEYS]
    assert len(ids) == len(set(ids))
    assert all(spec.keys for spec in ALL_KEYS)


def test_the_estop_binding_has_priority_so_no_widget_can_shadow_it() -> None:
    estop = next(spec for spec in ALL_KEYS if spec.id == "estop")
    assert estop.priority and estop.binding().priority


def test_config_keys_map_binding_ids_and_reject_unknown_ones() -> None:
    assert keymap_from_config({"jog_base_plus": "z", "estop": "f10, ctrl+c"}) == {
        "jog_base_plus": "z", "estop": "f10,ctrl+c"}
    with pytest.raises(ConfigError, match="jog_bsae_plus"):
        keymap_from_config({"jog_bsae_plus": "z"})
    with pytest.raises(ConfigError, match="key name"):
        keymap_from_config({"home": ""})


def test_the_help_lists_every_binding_with_its_current_key() -> None:
    text = help_markup({"home": "f6"})
    for binding_id in KEY_IDS:
        assert binding_id in text
    home_line = next(line for line in text.splitlines() if line.rstrip().endswith("home[/]"))
    assert "f6" in home_line


def test_the_help_lists_what_to_say_grouped_by_intent() -> None:
    from console.engine.conversation import phrasebook
    from console.voice.grammar import load_grammar

    phrases = phrasebook(load_grammar())
    text = help_markup({}, phrases)
    say = text[text.index("[b]Say[/b]"):]
    for intent, examples in phrases.items():
        line = next(line for line in say.splitlines() if line.strip().startswith(intent + " "))
        assert all(example in line for example in examples)
    assert "[b]Say[/b]" not in help_markup({}), "no grammar, no list"


def test_bundled_themes_load_and_define_every_meaningful_colour() -> None:
    themes = {theme.name: theme for theme in discover_themes()}
    assert {"dark", "light", "high-contrast"} <= set(themes)
    for theme in themes.values():
        assert set(theme.variables) == set(VARIABLE_DEFAULTS), theme.name
    assert themes["light"].dark is False


def test_a_theme_file_with_a_typo_is_refused_with_its_name(tmp_path) -> None:
    bad = tmp_path / "mine.toml"
    bad.write_text((THEMES_DIR / "dark.toml").read_text().replace("arm-limit", "arm-limt"))
    with pytest.raises(ConfigError, match="mine.toml.*arm-limt"):
        load_theme(bad)


def test_user_themes_are_found_in_the_config_folder(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    folder = tmp_path / "armconsole" / "themes"
    folder.mkdir(parents=True)
    (folder / "mine.toml").write_text('name = "mine"\nprimary = "#123456"\n')
    assert "mine" in {theme.name for theme in discover_themes()}


class FakeTimers:
    """The deadman's timer factory, driven by hand (the real one is Textual's set_timer)."""

    def __init__(self) -> None:
        self.pending: list = []

    def __call__(self, delay, callback):
        timer = type("T", (), {"stopped": False})()
        timer.stop = lambda: setattr(timer, "stopped", True)
        self.pending.append((timer, callback))
        return timer

    def fire(self) -> None:
        live = [(t, cb) for t, cb in self.pending if not t.stopped]
        self.pending.clear()
        for _, callback in live:
            callback()


def test_the_deadman_halts_a_held_jog_when_the_repeats_stop_but_lets_a_tap_finish() -> None:
    now = [0.0]
    released = []
    timers = FakeTimers()
    deadman = Deadman(timers, lambda: released.append(now[0]), timeout_s=0.5, clock=lambda: now[0])

    deadman.pressed("jog base 1")  # a tap
    timers.fire()
    assert released == []

    for i in range(5):  # held: autorepeat every 40 ms
        now[0] = 10 + i * 0.04
        deadman.pressed("jog base 1")
    assert deadman.holding
    timers.fire()  # 0.5 s without a repeat
    assert released == [now[0]] and not deadman.holding


def test_the_deadman_ends_a_hold_when_another_key_takes_over() -> None:
    now = [0.0]
    released = []
    deadman = Deadman(FakeTimers(), lambda: released.append(True), timeout_s=0.5, clock=lambda: now[0])
    for i in range(3):
        now[0] = i * 0.04
        deadman.pressed("jog base 1")
    deadman.pressed("jog elbow -1")
    assert released == [True]


def test_jog_steps_start_at_the_configured_step_and_stay_in_range() -> None:
    steps = JogSteps(5.0, 10.0)
    assert (steps.joint_deg, steps.cartesian_mm) == (5.0, 10.0)
    for _ in range(10):
        steps.change(1)
    assert steps.joint_deg == max(steps.joint_steps)
    for _ in range(10):
        steps.change(-1)
    assert steps.joint_deg == min(steps.joint_steps)
    assert JogSteps(3.0, None).joint_deg == 3.0


def test_the_limit_bar_marks_angle_and_target_and_warns_near_a_limit() -> None:
    middle = limit_bar(0.0, 45.0, -90.0, 90.0, 11)
    assert "$arm-target" in middle and "●" in middle and "◇" in middle
    assert middle.index("●") < middle.index("◇")  # the target is to the right of the angle
    assert "$arm-limit" in limit_bar(89.0, 89.0, -90.0, 90.0, 11)
    assert "$arm-limit" in level_meter(-3.0, 10) and "$arm-ok" in level_meter(-30.0, 10)


def test_docs_console_md_lists_every_binding_id() -> None:
    from tests.helpers import REPO

    doc = (REPO / "docs" / "console.md").read_text(encoding="utf-8")
    missing = sorted(i for i in KEY_IDS if f"`{i}`" not in doc)
    assert not missing, f"docs/console.md does not document {missing}"


def test_an_unknown_binding_id_in_the_config_stops_the_console_with_a_clear_message(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    config = tmp_path / "config.toml"
    config.write_text('[tui.keys]\njog_bsae_plus = "z"\n')
    armconsole = Path(sys.executable).with_name("armconsole")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path)}
    result = subprocess.run([str(armconsole), "--config", str(config), "run"], capture_output=True, text=True,
                            env=env, timeout=60)
    assert result.returncode != 0
    assert "jog_bsae_plus" in result.stderr and "Traceback" not in result.stderr


def test_the_key_table_is_plain_data_and_the_tui_adds_only_the_bindings() -> None:
    from console import keys

    assert [spec.id for spec in keys.ALL_KEYS] == [spec.id for spec in ALL_KEYS]
    assert keys.DEFAULT_KEYS["estop"] == "ctrl+c,f12" and keys.ESTOP_KEYS == ("ctrl+c", "f12")
    assert keys.keymap_problems({}) == []  # the defaults bind every key once


@pytest.mark.parametrize(("keys", "problem"), [
    ({"estop": "q"}, 'estop = "q" drops ctrl+c and f12'),
    ({"estop": "f10"}, 'never remove these: estop = "ctrl+c,f12,f10"'),
    ({"quit": "ctrl+c"}, 'quit = "ctrl+c" takes ctrl+c, an e-stop key'),
    ({"estop": "ctrl+c,f12,q"}, 'estop = "ctrl+c,f12,q" takes q, already the key of jog_base_plus'),
    ({"home": "o"}, 'home = "o" takes o, already the key of gripper_open'),
    ({"nope": "x"}, "unknown binding id(s) nope"),
    ({"": "x"}, 'unknown binding id(s) ""'),
    ({"home": " , "}, 'home must be a key name'),
])
def test_a_remap_that_loses_or_shadows_a_key_is_a_problem(keys, problem) -> None:
    from console.keys import keymap_problems

    problems = keymap_problems(keys)
    assert problems and problem in problems[0], problems


@pytest.mark.parametrize("keys", [{"estop": "ctrl+c,f12,f10"}, {"jog_base_plus": "z"},
                                  {"jog_base_plus": "w", "jog_shoulder_plus": "z"}])
def test_remaps_that_keep_every_key_alive_are_fine(keys) -> None:
    from console.keys import keymap_problems

    assert keymap_problems(keys) == []
