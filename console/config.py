"""The configuration file: TOML, every value with a default, every mistake reported precisely.

Where it is: ``--config PATH``, else ``$ARMCONSOLE_CONFIG``, else ``$XDG_CONFIG_HOME/armconsole/config.toml``
(``~/.config/armconsole/config.toml``). A missing file means all defaults; a file that exists but cannot be
used stops the program with a ``ConfigError`` naming the file, the key and what was expected, because a
half-understood arm configuration is worse than none.

Each section is a dataclass whose fields carry their documentation and allowed range in ``field`` metadata;
the validator and the commented default file (``armconsole config --print-default``) are both generated from
those dataclasses, so they cannot disagree. Layers that need a setting add a field to their section here.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from console import config_checks
from console.arm.model import JOINTS, ArmModel
from console.errors import ConfigError, one_line

ENV_VAR = "ARMCONSOLE_CONFIG"

#: No setting nests deeper than a table of tables (``[motion.max_speed_deg_s]``) or a list in a table; a
#: value nested deeper is a mistake, and checking it would only recurse through the attacker's structure.
MAX_NESTING = 4

#: The longest preview of a wrong value in a message: the message stays one readable line.
PREVIEW_CHARS = 60



def setting(default: Any, doc: str, *, min: float | None = None, max: float | None = None,
            choices: tuple[Any, ...] | None = None) -> Any:
    """A dataclass field with the documentation and range that validation and the default file use."""
    meta = {"doc": doc, "min": min, "max": max, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class ArmSection:
    d1: float = setting(69.85, "table to shoulder axis (mm)", min=1, max=1000)
    l1: float = setting(120.65, "humerus, shoulder to elbow (mm)", min=1, max=1000)
    l2: float = setting(127.0, "ulna, elbow to wrist (mm)", min=1, max=1000)
    l3: float = setting(107.95, "wrist to fingertip (mm)", min=1, max=1000)
    z_min: float = setting(10.0, "lowest height any arm point may reach: the table plus a margin (mm)",
                           min=-500, max=500)
    gripper_open_deg: float = setting(55.0, "gripper angle when open (deg)", min=-90, max=90)
    gripper_closed_deg: float = setting(5.0, "gripper angle when closed (deg)", min=-90, max=90)


@dataclass
class JointSection:
    channel: int = setting(0, "servo channel 0-5 (wrist rotate and gripper are swapped on some arms)",
                           min=0, max=5)
    min_deg: float = setting(-85.0, "lowest angle the console will command (deg)", min=-180, max=180)
    max_deg: float = setting(85.0, "highest angle the console will command (deg)", min=-180, max=180)
    home_deg: float = setting(0.0, "angle in the home pose (deg)", min=-180, max=180)
    park_deg: float = setting(0.0, "angle in the park (rest) pose (deg)", min=-180, max=180)


@dataclass
class ServoSection:
    center_us: float = setting(1500.0, "pulse width at the centre angle (us)", min=500, max=2500)
    center_deg: float = setting(0.0, "joint angle at the centre pulse (deg)", min=-180, max=180)
    us_per_deg: float = setting(10.0, "pulse change per degree (us/deg; HS-422 is about 10)", min=1, max=50)
    direction: int = setting(1, "1 or -1: which way a longer pulse turns the joint", choices=(1, -1))
    min_us: int = setting(600, "shortest pulse ever sent on this channel (us)", min=500, max=2500)
    max_us: int = setting(2400, "longest pulse ever sent on this channel (us)", min=500, max=2500)


@dataclass
class LinkSection:
    port: str = setting("", "serial port or pyserial URL; empty starts the simulated arm")
    baud: int = setting(115200, "serial speed", choices=(9600, 19200, 38400, 57600, 115200))
    board: str = setting("binary", "binary (the project's PIC board: acks, CRC) or ssc32 (stock Lynxmotion)",
                         choices=("binary", "ssc32"))
    ack_timeout_ms: int = setting(40, "time to wait for an ACK before a retry (ms)", min=1, max=5000)
    retries: int = setting(3, "retries of an unacknowledged frame before the link is degraded", min=0, max=20)
    heartbeat_ms: int = setting(100, "heartbeat period that feeds the firmware watchdog (ms)", min=10, max=10000)
    watchdog_ms: int = setting(500, "firmware holds the arm when no frame arrives for this long; 0 disables",
                               min=0, max=60000)
    status_poll_ms: int = setting(250, "status polling period (ms)", min=10, max=10000)
    stream_hz: int = setting(50, "setpoint rate while moving (Hz)", min=1, max=100)
    stall_ms: int = setting(0, "no answer from the board for this long stops the motion (ms); 0: three "
                               "stream frames plus the ACK timeout (500 for the simulated arm)", min=0, max=60000)
    connect_timeout_s: float = setting(5.0, "how long to wait for the board to answer at connect (s)",
                                       min=0.1, max=120)
    limp_on_exit: bool = setting(False, "turn the servos off (limp) when the console exits, after holding; "
                                        "off keeps them holding the last pose")


@dataclass
class VoiceSection:
    backend: str = setting("pocketsphinx", "speech recognizer", choices=("pocketsphinx", "vosk"))
    model: str = setting("", "vosk model folder (empty: $VOSK_MODEL_PATH, else none)")
    device: str = setting("", "microphone name or index (empty: the default input)")
    listen: str = setting("on", "listening at start", choices=("on", "off", "push_to_talk"))
    grammar_files: list[str] = setting([], "extra command grammar files (TOML) that extend the built-in one")
    min_confidence: float = setting(0.0, "finals below this confidence are rejected", min=0, max=1)
    profile: str = setting("", "voice profile to adapt pocketsphinx to (armconsole train NAME); empty: none")
    confirm_amount_twins: bool = setting(
        True, "read back a spoken amount that has a twin (fifteen / fifty two) before the arm moves")


def _per_joint(values: tuple[float, ...]) -> dict[str, float]:
    return dict(zip(JOINTS, values))


@dataclass
class MotionSection:
    speed_percent: float = setting(50.0, "global speed scale at start (percent of the limits below)",
                                   min=1, max=100)
    max_speed_deg_s: dict[str, float] = setting(
        _per_joint((120.0, 90.0, 120.0, 150.0, 180.0, 180.0)),
        "per-joint speed limit (deg/s; the HS-422 does about 286 unloaded)", min=1, max=286)
    max_accel_deg_s2: dict[str, float] = setting(
        _per_joint((400.0, 300.0, 400.0, 500.0, 600.0, 600.0)), "per-joint acceleration limit (deg/s^2)",
        min=1, max=5000)
    jog_step_deg: float = setting(5.0, "joint jog step (deg)", min=0.1, max=45)
    cartesian_step_mm: float = setting(10.0, "fingertip jog step (mm)", min=0.5, max=100)


@dataclass
class ActionsSection:
    pick_xyz: list[float] = setting([180.0, 0.0, 20.0], "where pick (and pick and place) takes from when no "
                                    "spot or pose is named and no pose called pick is saved: x, y, z (mm)")
    place_xyz: list[float] = setting([150.0, 120.0, 20.0], "where place puts down when no spot or pose is "
                                     "named and no pose called place is saved: x, y, z (mm)")


@dataclass
class PosesSection:
    file: str = setting("", "pose file (empty: $XDG_DATA_HOME/armconsole/poses.toml)")


@dataclass
class SpeechSection:
    enabled: str = setting("auto", "spoken replies: auto is off over SSH", choices=("auto", "on", "off"))
    command: str = setting("espeak-ng", "text-to-speech command; the text is its last argument")


@dataclass
class TuiSection:
    theme: str = setting("dark", "colour theme (dark, light, high-contrast, ...)")
    keys: dict[str, str] = setting({}, "key remaps: binding id = \"key\" (see docs/console.md)")


@dataclass
class SessionSection:
    record: bool = setting(True, "record every run's events to $XDG_STATE_HOME/armconsole/sessions (armconsole "
                                 "sessions lists them, armconsole replay plays one back)")
    keep: int = setting(20, "sessions kept: the oldest are deleted when a new one starts", min=1, max=100000)
    max_mb: float = setting(200.0, "most space the kept sessions may take together (MB); one session that "
                                   "grows past it stops recording", min=1, max=1000000)
    record_audio: bool = setting(False, "also keep each utterance's audio as a WAV beside the log: a recording "
                                        "of the people near the microphone")


def _joint_defaults() -> dict[str, JointSection]:
    return {
        spec.name: JointSection(spec.channel, spec.min_deg, spec.max_deg, spec.home_deg, spec.park_deg)
        for spec in ArmModel.lynx6().joints
    }


def _servo_defaults() -> dict[str, ServoSection]:
    out = {}
    for spec in ArmModel.lynx6().joints:
        s = spec.servo
        out[spec.name] = ServoSection(s.center_us, s.center_deg, s.us_per_deg, s.direction, s.min_us, s.max_us)
    return out


@dataclass
class Config:
    arm: ArmSection = field(default_factory=ArmSection)
    joints: dict[str, JointSection] = field(default_factory=_joint_defaults)
    servo: dict[str, ServoSection] = field(default_factory=_servo_defaults)
    link: LinkSection = field(default_factory=LinkSection)
    voice: VoiceSection = field(default_factory=VoiceSection)
    motion: MotionSection = field(default_factory=MotionSection)
    poses: PosesSection = field(default_factory=PosesSection)
    actions: ActionsSection = field(default_factory=ActionsSection)
    speech: SpeechSection = field(default_factory=SpeechSection)
    tui: TuiSection = field(default_factory=TuiSection)
    session: SessionSection = field(default_factory=SessionSection)
    #: where it was read from (None: defaults only)
    source: Path | None = field(default=None, compare=False)

    def arm_model(self) -> ArmModel:
        return ArmModel.from_config(self)


PER_JOINT_TABLES = {"joints": JointSection, "servo": ServoSection}


# ---------------------------------------------------------------------------------------------- locating


def xdg_config_home() -> Path:
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")


def xdg_data_home() -> Path:
    return Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")


def config_path(cli_value: str | os.PathLike[str] | None = None) -> Path:
    """The config file the user meant: the CLI flag, then the environment, then the XDG location."""
    if cli_value:
        return Path(cli_value).expanduser()
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    return xdg_config_home() / "armconsole" / "config.toml"


def load_config(path: str | os.PathLike[str] | None = None, *, checks: str | None = "load") -> Config:
    """Read and validate the config. An explicitly named file must exist; the default one may not.

    ``checks`` names the cross-checks to run (console.config_checks): "load" those every command needs,
    "run" also those the console needs (``armconsole run``), None none (``config --check`` runs and lists
    them itself).

    Every OS error on the way (an unreadable folder, a name too long, a directory given as the file) is a
    ``ConfigError`` naming the path: nothing here reaches the user as a traceback."""
    explicit = bool(path) or bool(os.environ.get(ENV_VAR))
    try:
        target = config_path(path)
    except RuntimeError as err:  # Path.home() / expanduser without a home directory
        raise ConfigError(f"cannot locate the config file ({err}); set HOME, XDG_CONFIG_HOME or pass "
                          f"--config PATH") from None
    try:
        exists = target.exists()
        text = target.read_text(encoding="utf-8") if exists else None
    except IsADirectoryError:
        raise ConfigError(f"{target}: is a directory, not a config file; pass the file itself "
                          f"(--config {target / 'config.toml'})") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{target}: cannot read the config file: not UTF-8 text ({err.reason} at byte "
                          f"{err.start}); save it as UTF-8") from None
    except OSError as err:
        raise ConfigError(f"{target}: cannot read the config file: {err.strerror or err}; check the path and "
                          f"its permissions (ls -ld {target.parent})") from None
    if text is None:
        if explicit:
            raise ConfigError(f"{target}: config file not found (create one with "
                              f"'armconsole config --print-default > {target}')")
        return Config()
    return parse_config(text, target, checks=checks)


def parse_config(text: str, source: Path | None = None, *, checks: str | None = "load") -> Config:
    """Parse and validate a config text; ``checks`` as for ``load_config``."""
    where = str(source) if source else "<config>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: invalid TOML: {err}") from err
    except RecursionError:
        raise ConfigError(f"{where}: arrays or tables nested too deeply to read; no setting nests more "
                          f"than {MAX_NESTING - 1} levels") from None
    _check_nesting(data, where)
    config = Config(source=source)
    for key, value in data.items():
        if key in PER_JOINT_TABLES:
            _merge_per_joint(config, key, value, where)
        elif key in _section_names():
            current = getattr(config, key)
            setattr(config, key, _merge_section(current, value, where, key))
        else:
            raise ConfigError(f"{where}: unknown section [{key_name(key)}]; sections are "
                              f"{', '.join(sorted(_section_names() | set(PER_JOINT_TABLES)))}")
    if checks not in ("load", "run", None):
        raise ValueError(f"checks must be 'load', 'run' or None, got {checks!r}")
    if checks is not None:
        config_checks.require(config, where, run=checks == "run")
    return config


def _check_nesting(data: Mapping[str, Any], where: str) -> None:
    """Refuse values nested deeper than any setting, without recursing (the structure is the user's)."""
    stack: list[tuple[Any, tuple[str, ...], int]] = [(data, (), 1)]
    while stack:
        value, path, depth = stack.pop()
        if depth > MAX_NESTING:
            names = [key_name(part) for part in path]
            section = f"[{'.'.join(names[:-1])}] {names[-1]}" if len(names) > 1 else f"[{names[0]}]"
            raise ConfigError(f"{where}: {section}: arrays or tables nested more than {MAX_NESTING - 1} "
                              f"levels deep; no setting looks like that (see armconsole config --print-default)")
        if isinstance(value, Mapping):
            stack.extend((v, (*path, str(k)), depth + 1) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, path, depth + 1) for v in value)


def _section_names() -> set[str]:
    return {f.name for f in dataclasses.fields(Config)} - set(PER_JOINT_TABLES) - {"source"}


# ---------------------------------------------------------------------------------------------- validation


def _merge_per_joint(config: Config, table: str, value: Any, where: str) -> None:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: [{table}] must be a table of joints ({', '.join(JOINTS)})")
    current = getattr(config, table)
    for joint, sub in value.items():
        if joint not in JOINTS:
            raise ConfigError(f"{where}: unknown joint [{table}.{key_name(joint)}]; joints are "
                              f"{', '.join(JOINTS)}")
        current[joint] = _merge_section(current[joint], sub, where, f"{table}.{joint}")


def _merge_section(current: Any, value: Any, where: str, name: str) -> Any:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: [{name}] must be a table, got {_describe(value)}")
    hints = get_type_hints(type(current))
    fields = {f.name: f for f in dataclasses.fields(current)}
    changes = {}
    for key, raw in value.items():
        if key not in fields:
            raise ConfigError(f"{where}: unknown key {key_name(key)!r} in [{name}]; keys are {', '.join(fields)}")
        changes[key] = _coerce(raw, hints[key], fields[key].metadata, where, f"[{name}] {key}", current, key)
    return dataclasses.replace(current, **changes)


def _coerce(raw: Any, hint: Any, meta: Mapping[str, Any], where: str, label: str, current: Any,
            key: str) -> Any:
    origin = get_origin(hint)
    if origin is dict:
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{where}: {label}: expected a table, got {_describe(raw)}")
        value_type = get_args(hint)[1]
        merged = dict(getattr(current, key))
        known_keys = set(merged) if merged else None
        for sub_key, sub_raw in raw.items():
            if known_keys is not None and sub_key not in known_keys:
                raise ConfigError(f"{where}: {label}: unknown key {key_name(sub_key)!r}; keys are "
                                  f"{', '.join(sorted(known_keys))}")
            merged[sub_key] = _scalar(sub_raw, value_type, meta, where, f"{label}.{key_name(sub_key)}")
        return merged
    if origin is list:
        item_type = get_args(hint)[0]
        if not isinstance(raw, list):
            raise ConfigError(f"{where}: {label}: expected a list, got {_describe(raw)}")
        return [_scalar(item, item_type, {}, where, f"{label}[{i}]") for i, item in enumerate(raw)]
    return _scalar(raw, hint, meta, where, label)


def _scalar(raw: Any, kind: Any, meta: Mapping[str, Any], where: str, label: str) -> Any:
    choices = meta.get("choices")
    if kind is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ConfigError(f"{where}: {label}: expected a number, got {_describe(raw)}")
        if not math.isfinite(raw):
            raise ConfigError(f"{where}: {label}: expected a finite number{_range_hint(meta)}, got {raw}")
        value: Any = float(raw)
    elif kind is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ConfigError(f"{where}: {label}: expected a whole number, got {_describe(raw)}")
        value = raw
    elif kind is str:
        if isinstance(raw, bool) and choices and {"on", "off"} <= set(choices):
            raw = "on" if raw else "off"  # what most people write for a switch: true/false mean on/off
        if not isinstance(raw, str):
            raise ConfigError(f"{where}: {label}: expected a string, got {_describe(raw)}")
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in raw):
            raise ConfigError(f"{where}: {label}: expected text without control characters (newlines, "
                              f"tabs, ...), got {_describe(raw)}")
        value = raw
    elif kind is bool:
        if not isinstance(raw, bool):
            raise ConfigError(f"{where}: {label}: expected true or false, got {_describe(raw)}")
        value = raw
    else:  # pragma: no cover - a programming error in a section definition
        raise TypeError(f"unsupported config type {kind!r}")
    if choices and value not in choices:
        expected = ", ".join(json.dumps(c) for c in choices)
        raise ConfigError(f"{where}: {label}: expected one of {expected}, got {_preview(raw)}")
    low, high = meta.get("min"), meta.get("max")
    if low is not None and value < low or high is not None and value > high:
        raise ConfigError(f"{where}: {label}: expected a value{_range_hint(meta)}, got {raw}")
    return value


def _range_hint(meta: Mapping[str, Any]) -> str:
    low, high = meta.get("min"), meta.get("max")
    if low is not None and high is not None:
        return f" from {low:g} to {high:g}"
    if low is not None:
        return f" of at least {low:g}"
    if high is not None:
        return f" of at most {high:g}"
    return ""


def key_name(key: object) -> str:
    """A key as a message may print it: itself when plain, else quoted and cut (a key can hold a newline)."""
    text = str(key)
    if text.isprintable() and len(text) <= PREVIEW_CHARS:
        return text
    return _preview(text)


def _describe(value: Any) -> str:
    kind = {bool: "a boolean", int: "a whole number", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)
    return f"{kind} ({_preview(value)})"


def _preview(value: Any) -> str:
    """The value as JSON, cut to one short line (a wrong value may be a huge or deeply nested one)."""
    try:
        text = one_line(json.dumps(value, default=str, ensure_ascii=False))
    except (RecursionError, ValueError):
        text = "..."
    return text if len(text) <= PREVIEW_CHARS else text[:PREVIEW_CHARS - 3] + "..."


# ---------------------------------------------------------------------------------------------- default file


def default_config_text() -> str:
    """A commented config file holding every default; loading it gives ``Config()`` back."""
    config = Config()
    lines = [
        "# armconsole configuration (TOML). Every key is optional: delete what you don't change.",
        "# Lengths in mm, angles in degrees, pulses in microseconds, times in milliseconds.",
        "",
    ]
    for name in ("arm",):
        lines += _section_text(name, getattr(config, name))
    for table in PER_JOINT_TABLES:
        for joint in JOINTS:
            lines += _section_text(f"{table}.{joint}", getattr(config, table)[joint])
    for name in ("link", "voice", "motion", "poses", "actions", "speech", "tui"):
        lines += _section_text(name, getattr(config, name))
    return "\n".join(lines).rstrip() + "\n"


def _section_text(name: str, section: Any) -> list[str]:
    lines = [f"[{name}]"]
    tables = []
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        doc = f.metadata.get("doc", "")
        if isinstance(value, dict):
            tables.append((f.name, value, doc))
            continue
        lines.append(f"# {doc}{_range_note(f.metadata)}")
        lines.append(f"{f.name} = {_toml_value(value)}")
    lines.append("")
    for key, value, doc in tables:
        lines.append(f"# {doc}")
        lines.append(f"[{name}.{key}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in value.items()]
        lines.append("")
    return lines


def _range_note(meta: Mapping[str, Any]) -> str:
    if meta.get("choices"):
        return " (one of: " + ", ".join(str(c) for c in meta["choices"]) + ")"
    if meta.get("min") is not None:
        return f" ({meta['min']:g} to {meta['max']:g})"
    return ""


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (int, str)):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")  # pragma: no cover
