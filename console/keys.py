"""Every key binding of the console, each with a stable id the user can remap: the table and its rules.

Why one table: the footer, the help screen, the docs and the config all need
the same list, so it lives here once. It is plain data (no Textual) so that
`armconsole config --check` checks a `[tui] keys` table without loading the
TUI; console/tui/keymap.py turns it into Textual bindings. Textual applies
remaps by binding id (`App.set_keymap`), so the config's `[tui] keys` table
maps ids to keys, e.g.

    [tui.keys]
    estop = "ctrl+c,f12"
    jog_base_plus = "left_square_bracket"

Key choices (see docs/console.md for the full map):

- Emergency stop is ``ctrl+c`` and ``f12``, bound on the App with
  ``priority=True`` so it wins on every screen, in every dialog and while the
  command line has focus. Ctrl+C is every terminal user's reflex for "stop
  that"; quitting is ``ctrl+q``. Escape was rejected: Textual's command palette
  and dialogs need it to close, and a stop key must never be shadowed.
- Joints jog in column pairs: the top letter row moves a joint in the positive
  direction, the home row below it in the negative one (q/a base, w/s shoulder,
  e/d elbow, r/f wrist, t/g wrist rotate, y/h gripper). Letters are plain,
  non-priority bindings, so typing in the command line never jogs the arm.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass

from console.errors import ConfigError, one_line

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")

#: (positive key, negative key) per joint, in JOINTS order.
JOG_KEYS = (("q", "a"), ("w", "s"), ("e", "d"), ("r", "f"), ("t", "g"), ("y", "h"))


@dataclass(frozen=True)
class KeySpec:
    """One remappable binding: the id is what the config names."""

    id: str
    keys: str
    action: str
    description: str
    group: str
    show: bool = False
    priority: bool = False
    help: str = ""  # the longer text of the help screen and docs (the footer shows ``description``)

    @property
    def explanation(self) -> str:
        return self.help or self.description


def _jog_specs() -> list[KeySpec]:
    specs = []
    for joint, (plus, minus) in zip(JOINTS, JOG_KEYS):
        label = joint.replace("_", " ")
        specs.append(KeySpec(f"jog_{joint}_plus", plus, f"jog('{joint}', 1)", f"{label} +", "Jog joints"))
        specs.append(KeySpec(f"jog_{joint}_minus", minus, f"jog('{joint}', -1)", f"{label} -", "Jog joints"))
    return specs


APP_KEYS: tuple[KeySpec, ...] = (
    KeySpec("estop", "ctrl+c,f12", "estop", "E-STOP", "Safety", show=True, priority=True,
            help="stop now, on every screen; motion locked until resume"),
    KeySpec("resume", "ctrl+r", "resume", "Resume", "Safety", help="clear the e-stop latch (the arm stays put)"),
    KeySpec("help", "f1,question_mark", "help", "Help", "Screens", show=True, help="this list of keys"),
    KeySpec("quit", "ctrl+q", "quit", "Quit", "Screens", help="quit: stops the motion and closes the link first"),
    KeySpec("theme_next", "ctrl+t", "next_theme", "Next theme", "Screens", help="next colour theme"),
)

MAIN_KEYS: tuple[KeySpec, ...] = (
    *_jog_specs(),
    KeySpec("cart_forward", "up", "jog_cartesian(1, 0, 0)", "tip forward (+x)", "Jog fingertip"),
    KeySpec("cart_back", "down", "jog_cartesian(-1, 0, 0)", "tip back (-x)", "Jog fingertip"),
    KeySpec("cart_left", "left", "jog_cartesian(0, 1, 0)", "tip left (+y)", "Jog fingertip"),
    KeySpec("cart_right", "right", "jog_cartesian(0, -1, 0)", "tip right (-y)", "Jog fingertip"),
    KeySpec("cart_up", "pageup", "jog_cartesian(0, 0, 1)", "tip up (+z)", "Jog fingertip"),
    KeySpec("cart_down", "pagedown", "jog_cartesian(0, 0, -1)", "tip down (-z)", "Jog fingertip"),
    KeySpec("step_smaller", "left_square_bracket", "step(-1)", "smaller step", "Jog step",
            help="smaller jog step (joints and fingertip)"),
    KeySpec("step_larger", "right_square_bracket", "step(1)", "larger step", "Jog step",
            help="larger jog step (joints and fingertip)"),
    KeySpec("gripper_open", "o", "gripper('open')", "Open", "Motion", show=True, help="open the gripper"),
    KeySpec("gripper_close", "c", "gripper('close')", "Close", "Motion", show=True, help="close the gripper"),
    KeySpec("home", "home,0", "home", "Home", "Motion", show=True, help="go to the home pose"),
    KeySpec("undo", "ctrl+z", "undo", "Undo", "Motion", help="undo the last motion: back to the pose before it"),
    KeySpec("speed_down", "minus", "speed(-10)", "slower", "Motion", help="speed -10 %"),
    KeySpec("speed_up", "plus,equals_sign", "speed(10)", "faster", "Motion", help="speed +10 %"),
    KeySpec("listen_toggle", "l", "toggle_listening", "Listen", "Voice", show=True,
            help="listening mode: off, on, push-to-talk"),
    KeySpec("push_to_talk", "v", "push_to_talk", "Talk", "Voice",
            help="push-to-talk: press to talk, press again to stop (no key releases in terminals)"),
    KeySpec("demo_next", "n", "demo", "Demo clip", "Voice", help="play the next bundled demo recording"),
    KeySpec("voice_training", "T", "train_voice", "Train voice", "Voice",
            help="train the recognizer on your voice: read the prompts into the microphone"),
    KeySpec("calibration", "C", "calibrate", "Calibrate", "Screens",
            help="guided servo calibration: reference positions, end stops, a test sweep, save"),
    KeySpec("command_line", "colon,slash", "focus_command", "Type", "Screens", show=True,
            help="type a command as it would be spoken"),
    KeySpec("pose_editor", "p", "poses", "Poses", "Screens", show=True, help="the pose editor"),
    KeySpec("port_chooser", "P", "ports", "Port", "Link", help="choose a serial port or the simulated arm"),
    KeySpec("link_toggle", "k", "toggle_link", "Link", "Link", show=True, help="disconnect / connect the link"),
    # Only while replaying a recorded session (armconsole replay FILE); hidden otherwise.
    KeySpec("replay_pause", "space", "replay_pause", "Pause", "Replay", show=True,
            help="replay: pause / play"),
    KeySpec("replay_step", "full_stop", "replay_step", "Step", "Replay", show=True,
            help="replay: pause and show the next recorded event"),
    KeySpec("replay_back", "less_than_sign", "replay_seek(-10)", "-10 s", "Replay", show=True,
            help="replay: back 10 seconds"),
    KeySpec("replay_forward", "greater_than_sign", "replay_seek(10)", "+10 s", "Replay", show=True,
            help="replay: forward 10 seconds"),
    KeySpec("replay_slower", "x", "replay_speed(0.5)", "slower", "Replay", help="replay: half the speed"),
    KeySpec("replay_faster", "X", "replay_speed(2)", "faster", "Replay", help="replay: double the speed"),
)

ALL_KEYS: tuple[KeySpec, ...] = APP_KEYS + MAIN_KEYS
KEY_IDS = frozenset(spec.id for spec in ALL_KEYS)


ESTOP_ID = "estop"

#: The e-stop keys no remap may take away: a remap may add keys to the e-stop, never remove these.
ESTOP_KEYS: tuple[str, ...] = ("ctrl+c", "f12")

DEFAULT_KEYS: dict[str, str] = {spec.id: spec.keys for spec in ALL_KEYS}


def split_keys(value: str) -> list[str]:
    """The keys of one binding string: ``"f10, ctrl+c"`` -> ``["f10", "ctrl+c"]``."""
    return [key for key in value.replace(" ", "").split(",") if key]


def _id(binding_id: object) -> str:
    """An id as a message prints it: quoted unless it looks like an id (it may be empty or hold a newline)."""
    text = str(binding_id)
    return text if re.fullmatch(r"[A-Za-z0-9_]{1,40}", text) else _quoted(text[:40])


def _quoted(value: str) -> str:
    return one_line(json.dumps(value, ensure_ascii=False))


def keymap_from_config(keys: Mapping[str, str] | None) -> dict[str, str]:
    """Validate a `[tui] keys` table (binding id -> key string) for `App.set_keymap`.

    An unknown id is a user error, not a silent no-op: a typo in the config would
    otherwise leave the user believing a key was moved when it was not.
    """
    if not keys:
        return {}
    unknown = sorted(str(k) for k in set(keys) - KEY_IDS)
    if unknown:
        raise ConfigError(
            f"[tui] keys: unknown binding id(s) {', '.join(map(_id, unknown))}; "
            f"valid ids are listed by the help screen (F1) and docs/console.md"
        )
    keymap = {}
    for binding_id, value in keys.items():
        if not isinstance(value, str) or not split_keys(value):
            raise ConfigError(f"[tui] keys: {_id(binding_id)} must be a key name such as \"ctrl+x\" or \"f5\"")
        keymap[binding_id] = value.replace(" ", "")
    return keymap


def keymap_problems(keys: Mapping[str, str] | None) -> list[str]:
    """Everything wrong with a `[tui] keys` table, for the config check: unknown ids, empty keys, an e-stop
    without ctrl+c and f12, and one key on two bindings (one of them would never act: the e-stop's keys
    are its own, since a stop key must never be shadowed)."""
    try:
        keymap = keymap_from_config(keys)
    except ConfigError as err:
        return [str(err)]
    bound = {**DEFAULT_KEYS, **keymap}
    problems = []
    estop = split_keys(bound[ESTOP_ID])
    lost = [key for key in ESTOP_KEYS if key not in estop]
    if lost:
        taken = {k for spec in ALL_KEYS if spec.id != ESTOP_ID for k in split_keys(bound[spec.id])}
        wanted = ",".join([*ESTOP_KEYS, *(k for k in estop if k not in ESTOP_KEYS and k not in taken)])
        problems.append(f"[tui.keys] estop = {_quoted(bound[ESTOP_ID])} drops {' and '.join(lost)}: "
                        f"{' and '.join(ESTOP_KEYS)} always stop the arm; add keys, never remove these: "
                        f"estop = {_quoted(wanted)}")
    owner: dict[str, str] = {}
    for spec in ALL_KEYS:
        for key in split_keys(bound[spec.id]):
            first = owner.setdefault(key, spec.id)
            if first == spec.id:
                continue
            changed = spec.id if spec.id in keymap else first
            other = first if changed == spec.id else spec.id
            if other == ESTOP_ID:
                problems.append(f"[tui.keys] {changed} = {_quoted(bound[changed])} takes {key}, an e-stop key (a stop "
                                f"key is never shadowed); give {changed} another key")
            else:
                problems.append(f"[tui.keys] {changed} = {_quoted(bound[changed])} takes {key}, already the key of "
                                f"{other}; give one of them another key (set {other} too to move it)")
    return problems
