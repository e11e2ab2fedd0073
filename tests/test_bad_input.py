"""Issue 16: bad input never reaches a traceback. One test per row of the issue's table, run as a user runs
the program (``python -m console ...`` in a scratch home): the exit status, exactly one line on stderr that
names the file or key and the fix, and no "Traceback" anywhere. Then the property behind the table: random
TOML values of any kind for every config key give a clean ``config --check``, never a traceback.

Audio rows that need speech (the same utterance as mono, stereo, 24-bit EXTENSIBLE, float and 48 kHz gives
the same intent) use the real recognizer on a flite clip converted by sox; the WAV reader's own details are
in tests/test_voice_audio.py.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import io
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from console.arm.model import JOINTS
from console.cli import main
from console.config import PER_JOINT_TABLES, Config, parse_config
from tests.fixtures.audio import read_clip

pytestmark = pytest.mark.timeout(300)


# ---------------------------------------------------------------------------------------------------------
# running the program as a user does


@pytest.fixture
def home(tmp_path) -> Path:
    for sub in ("config", "data", "cwd"):
        (tmp_path / sub).mkdir()
    return tmp_path


def armconsole(home: Path, *args: object, timeout: float = 120,
               prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("ARMCONSOLE_CONFIG", "VOSK_MODEL_PATH")}
    env.update(XDG_CONFIG_HOME=str(home / "config"), XDG_DATA_HOME=str(home / "data"))
    return subprocess.run([*prefix, sys.executable, "-m", "console", *map(str, args)], cwd=home / "cwd", env=env,
                          capture_output=True, text=True, timeout=timeout)


#: Run as root without the capabilities that let root read any folder (setpriv, util-linux), so that a folder
#: with mode 0 is as unreadable to the console as it is to a user. Not root: nothing to drop.
AS_A_USER = (("setpriv", "--bounding-set=-dac_override,-dac_read_search",
              "--inh-caps=-dac_override,-dac_read_search") if os.geteuid() == 0 else ())


def no_traceback(run: subprocess.CompletedProcess[str]) -> None:
    assert "Traceback" not in run.stderr and "Traceback" not in run.stdout, run.stderr[-3000:]


def one_line_error(run: subprocess.CompletedProcess[str], status: int = 1) -> str:
    """The run failed with ``status`` and said why in exactly one line on stderr."""
    no_traceback(run)
    lines = run.stderr.splitlines()
    assert run.returncode == status, run.stderr
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("armconsole: error: ")
    return lines[0]


def events(run: subprocess.CompletedProcess[str]) -> list[dict]:
    return [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def script(home: Path, *lines: str) -> Path:
    return write(home / "script.txt", "\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------------------------------
# rows: config values and cross-checks, each through `config --check` and through `run`

NESTED = "[voice]\ngrammar_files = {}{}\n"

CONFIG_ROWS = [
    # nan / inf for a number
    ("[servo.base]\ncenter_us = nan\n", "[servo.base] center_us: expected a finite number from 500 to 2500, got nan"),
    ("[servo.elbow]\nus_per_deg = inf\n", "[servo.elbow] us_per_deg: expected a finite number from 1 to 50, got inf"),
    ("[motion]\nspeed_percent = nan\n", "[motion] speed_percent: expected a finite number from 1 to 100, got nan"),
    ("[link]\nconnect_timeout_s = -inf\n", "[link] connect_timeout_s: expected a finite number"),
    ("[motion.max_speed_deg_s]\nbase = nan\n", "[motion] max_speed_deg_s.base: expected a finite number"),
    ("[actions]\npick_xyz = [180, nan, 20]\n", "[actions] pick_xyz[1]: expected a finite number, got nan"),
    # deeply nested arrays
    (NESTED.format("[" * 4, "]" * 4), "[voice] grammar_files: arrays or tables nested more than 3 levels deep"),
    (NESTED.format("[" * 300, "]" * 300), "[voice] grammar_files: arrays or tables nested more than 3 levels deep"),
    (NESTED.format("[" * 5000, "]" * 5000), "arrays or tables nested too deeply to read"),
    ("[tui.keys]\nestop = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply to read"),
    # [tui] keys: unknown id, an e-stop that loses ctrl+c/f12, a binding that takes an e-stop key
    ('[tui.keys]\njog_bsae_plus = "z"\n', "[tui] keys: unknown binding id(s) jog_bsae_plus"),
    ('[tui.keys]\nestop = "q"\n', '[tui.keys] estop = "q" drops ctrl+c and f12: ctrl+c and f12 always stop '
                                 'the arm; add keys, never remove these: estop = "ctrl+c,f12"'),
    ('[tui.keys]\nestop = "ctrl+c"\n', 'drops f12: ctrl+c and f12 always stop the arm; add keys, never remove '
                                      'these: estop = "ctrl+c,f12"'),
    ('[tui.keys]\nquit = "f12"\n', '[tui.keys] quit = "f12" takes f12, an e-stop key'),
    ('[tui.keys]\njog_base_plus = "w"\n', '[tui.keys] jog_base_plus = "w" takes w, already the key of '
                                         'jog_shoulder_plus'),
    # gripper angles outside the gripper joint's limits
    ("[arm]\ngripper_open_deg = 89\n", "[arm] gripper_open_deg (89) is outside the gripper's limits 0 to 60 deg"),
    ("[joints.gripper]\nmax_deg = 40\n", "[arm] gripper_open_deg (55) is outside the gripper's limits 0 to 40"),
    # a watchdog shorter than the heartbeat
    ("[link]\nwatchdog_ms = 1\n", "[link] watchdog_ms (1) is shorter than 3 heartbeats (heartbeat_ms 100)"),
    ("[link]\nheartbeat_ms = 400\n", "set it to at least 1200, or 0 to turn the watchdog off"),
    # the other cross-checks of the "what to build"
    ("[joints.gripper]\nchannel = 4\n", "[joints.*] channel: each of channels 0-5 must be used exactly once"),
    ("[servo.base]\ncenter_us = 1400\n", "[servo.base] the joint limits -85 to 85 deg need pulses 550 to 2250 us"),
    ("[servo.base]\nmax_us = 2600\n", "[servo.base] max_us: expected a value from 500 to 2500, got 2600"),
    ("[joints.shoulder]\npark_deg = 5\n[joints.elbow]\npark_deg = 0\n[joints.wrist]\npark_deg = -85\n",
     "[joints.*] park_deg: in the park pose the fingertip would be 24.9 mm below the table limit"),
    ("[joints.base]\nhome_deg = 89\n", "[joints.base] home_deg: expected a value from -85 to 85"),
    # text that is not one line
    ('[link]\nport = "/dev/ttyS0\\nrm -rf"\n', "[link] port: expected text without control characters"),
]


@pytest.mark.parametrize(("text", "expected"), CONFIG_ROWS, ids=[row[1][:50] for row in CONFIG_ROWS])
def test_a_bad_config_is_one_line_from_config_check_and_from_run(home, text, expected) -> None:
    config = write(home / "config.toml", text)
    check = one_line_error(armconsole(home, "--config", config, "config", "--check"))
    assert check.startswith(f"armconsole: error: {config}: ") and expected in check
    run = one_line_error(armconsole(home, "--config", config, "run", "--headless", "--script",
                                    script(home, "open the gripper")))
    assert run.split(" (and ")[0] == check.split(" (and ")[0]  # one implementation: the same first problem


def test_config_check_prints_one_line_per_check_and_fails_on_any(home) -> None:
    config = write(home / "config.toml", '[arm]\ngripper_open_deg = 89\n[link]\nwatchdog_ms = 1\n')
    run = armconsole(home, "--config", config, "config", "--check")
    line = one_line_error(run)
    assert "(and 1 more problem: listed above)" in line
    checks = [x for x in run.stdout.splitlines() if x.startswith(("ok ", "FAIL "))]
    names = [x.split(None, 1)[1] for x in checks]
    for name in ("values:", "channel map:", "joint limits:", "home and park poses: inside", "servo pulse windows:",
                 "home and park poses: every arm point above", "servo calibration:", "gripper:", "watchdog:",
                 "key bindings:", "pose file:"):
        assert any(n.startswith(name) for n in names), (name, names)
    failed = [x for x in checks if x.startswith("FAIL")]
    assert [x.split(None, 1)[1].split(":")[0] for x in failed] == ["gripper", "watchdog"]


@pytest.mark.parametrize("text", [
    '[tui.keys]\nestop = "ctrl+c,f12,f10"\n',  # extra e-stop keys are fine
    "[link]\nwatchdog_ms = 0\n",  # the watchdog off
    "[link]\nwatchdog_ms = 300\n",  # exactly three heartbeats
    "[speech]\nenabled = true\n[voice]\nlisten = false\n",  # what most people write for a switch
])
def test_configs_that_are_fine_check_clean(home, text) -> None:
    config = write(home / "config.toml", text)
    run = armconsole(home, "--config", config, "config", "--check")
    no_traceback(run)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert run.stdout.rstrip().endswith(f"{config}: ok")
    assert "FAIL" not in run.stdout


def test_true_and_false_mean_on_and_off_for_switches() -> None:
    config = parse_config("[speech]\nenabled = true\n[voice]\nlisten = false\n")
    assert config.speech.enabled == "on" and config.voice.listen == "off"
    assert parse_config("[speech]\nenabled = false\n").speech.enabled == "off"


# ---------------------------------------------------------------------------------------------------------
# rows: OS errors on the config's path


def test_an_unusable_config_path_is_one_line(home) -> None:
    long_name = home / ("x" * 300 + ".toml")
    line = one_line_error(armconsole(home, "--config", long_name, "config", "--check"))
    assert "cannot read the config file: File name too long" in line
    line = one_line_error(armconsole(home, "--config", home / "config", "config", "--check"))
    assert f"{home / 'config'}: is a directory, not a config file" in line
    latin1 = home / "latin1.toml"
    latin1.write_bytes("[link]\nport = 'caf\xe9'\n".encode("latin-1"))
    line = one_line_error(armconsole(home, "--config", latin1, "run", "--headless"))
    assert "not UTF-8 text" in line


def test_an_unreadable_config_directory_is_one_line(home) -> None:
    folder = home / "config" / "armconsole"
    folder.mkdir()
    write(folder / "config.toml", "[link]\nbaud = 9600\n")
    folder.chmod(0)
    try:
        line = one_line_error(armconsole(home, "config", "--check", prefix=AS_A_USER))
        assert "cannot read the config file: Permission denied" in line and str(folder) in line
    finally:
        folder.chmod(0o755)


# ---------------------------------------------------------------------------------------------------------
# rows: audio files


def wav_bytes(samples: bytes, *, tag: int = 1, channels: int = 1, rate: int = 16000, bits: int = 16,
              extensible_as: int | None = None, data_size: int | None = None) -> bytes:
    """A WAV file by hand, so that every header field can be wrong on purpose."""
    block = channels * bits // 8
    if extensible_as is None:
        fmt = struct.pack("<HHIIHH", tag, channels, rate, rate * block, block, bits)
    else:
        guid = struct.pack("<H", extensible_as) + b"\x00\x00\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71"
        fmt = struct.pack("<HHIIHHHHI", 0xFFFE, channels, rate, rate * block, block, bits, 22, bits, 0) + guid
    size = len(samples) if data_size is None else data_size
    body = b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"data" + struct.pack("<I", size) + samples
    return b"RIFF" + struct.pack("<I", len(body)) + body


@pytest.fixture
def bad_wavs(home) -> dict[str, tuple[Path, str]]:
    """name -> (path, what the message must say)."""
    one_second = b"\x00\x01" * 16000
    folder = home / "wavs"
    folder.mkdir()
    files = {
        "truncated": (wav_bytes(one_second, data_size=64000), "truncated: the header promises 64000 bytes of "
                      "audio, the file holds 32000; re-record or re-export it"),
        "rate 0": (wav_bytes(one_second, rate=0), "damaged: the header says a sample rate of 0 Hz"),
        "no channels": (wav_bytes(one_second, channels=0), "damaged: the header says 0 channels"),
        "not audio": (b"hello, I am a text file\n", "not a PCM WAV file (no RIFF/WAVE header)"),
        "empty": (b"", "an empty file, not a WAV file"),
        "ADPCM": (wav_bytes(one_second, tag=2, bits=4), "compressed or unknown encoding (MS ADPCM), not PCM"),
        "no samples": (wav_bytes(b""), "holds no audio (0 samples)"),
    }
    out = {}
    for name, (data, message) in files.items():
        path = folder / (name.replace(" ", "_") + ".wav")
        path.write_bytes(data)
        out[name] = (path, message)
    (folder / "a_folder.wav").mkdir()
    out["a directory"] = (folder / "a_folder.wav", "is a directory, not a WAV file")
    out["missing"] = (folder / "missing.wav", "no such file")
    return out


BAD_WAVS = ("truncated", "rate 0", "no channels", "not audio", "empty", "ADPCM", "no samples", "a directory",
            "missing")


@pytest.mark.parametrize("name", BAD_WAVS)
def test_a_bad_wav_is_one_line_in_listen_and_in_run(home, bad_wavs, name) -> None:
    path, message = bad_wavs[name]
    line = one_line_error(armconsole(home, "listen", path))
    assert line == f"armconsole: error: {path}: {message}" or line.startswith(
        f"armconsole: error: {path}: {message}; convert it with `sox ")
    assert one_line_error(armconsole(home, "run", "--headless", "--wav", path)) == line


async def test_the_engine_reports_a_bad_wav_by_name_where_the_tui_demo_plays_it(make_engine, bad_wavs) -> None:
    engine, rec = await make_engine()
    path, message = bad_wavs["truncated"]
    assert not await engine.play_wav(path, realtime=False)
    errors = [e.data["message"] for e in rec.of("error")]
    assert errors and errors[-1].startswith(f"{path}: {message}")


@pytest.fixture(scope="module")
def utterance_variants(tmp_path_factory, clips) -> dict[str, Path]:
    """One flite utterance as a user might have it: the plain 16 kHz mono 16-bit clip, and sox's stereo,
    24-bit and 32-bit integer (both WAVE_FORMAT_EXTENSIBLE), 32-bit float and 48 kHz versions, plus a
    32-bit float EXTENSIBLE file written here (sox writes float as plain format 3)."""
    mono = clips.clip("open the gripper", "flite:slt")
    folder = tmp_path_factory.mktemp("variants")
    conversions = {
        "stereo": ["-c", "2"],
        "24-bit": ["-b", "24"],
        "32-bit": ["-b", "32"],
        "float": ["-e", "floating-point", "-b", "32"],
        "48 kHz": ["-r", "48000"],
        "48 kHz stereo 24-bit": ["-r", "48000", "-c", "2", "-b", "24"],
    }
    out = {"mono 16-bit": mono}
    for name, options in conversions.items():
        target = folder / (name.replace(" ", "_") + ".wav")
        subprocess.run(["sox", "-R", str(mono), *options, str(target)], check=True, capture_output=True)
        out[name] = target
    for name in ("24-bit", "32-bit"):
        assert struct.unpack("<H", out[name].read_bytes()[20:22])[0] == 0xFFFE, f"sox wrote {name} plain"
    samples = (read_clip(mono).astype(np.float32) / 32768.0).astype("<f4").tobytes()
    out["float EXTENSIBLE"] = folder / "float_extensible.wav"
    out["float EXTENSIBLE"].write_bytes(wav_bytes(samples, bits=32, extensible_as=3))
    return out


def test_the_same_utterance_in_every_format_gives_the_same_intent(home, utterance_variants) -> None:
    run = armconsole(home, "listen", "--json", *utterance_variants.values())
    no_traceback(run)
    assert run.returncode == 0, run.stderr
    intents = {}
    for event in events(run):
        if event["type"] == "intent":
            intents.setdefault(event["file"], (event["name"], event["slots"]))
    expected = ("gripper", {"action": "open"})
    assert {name: intents.get(str(path)) for name, path in utterance_variants.items()} == {
        name: expected for name in utterance_variants}


def test_run_wav_hears_a_48k_stereo_24bit_file(home, utterance_variants) -> None:
    path = utterance_variants["48 kHz stereo 24-bit"]
    run = armconsole(home, "--sim", "--headless", "--no-frames", "--wav", path)
    no_traceback(run)
    assert run.returncode == 0 and run.stderr == "", run.stdout[-2000:]
    heard = [e for e in events(run) if e["type"] == "intent"]
    assert heard and heard[0]["name"] == "gripper" and heard[0]["slots"] == {"action": "open"}, run.stdout[-2000:]
    assert not [e for e in events(run) if e["type"] == "error" and str(path) in e["message"]]


# ---------------------------------------------------------------------------------------------------------
# rows: poses


def poses_config(home: Path, poses_text: str | None) -> tuple[Path, Path]:
    poses = home / "poses.toml"
    if poses_text is not None:
        write(poses, poses_text)
    return write(home / "config.toml", f'[poses]\nfile = "{poses}"\n'), poses


def test_a_hand_written_pose_outside_the_limits_says_how_far_the_pose_is_outside(home) -> None:
    config, _ = poses_config(home, "[poses]\ntray = [200.0, 90.0, -90.0, 0.0, 0.0, 30.0]\n")
    run = armconsole(home, "--config", config, "run", "--headless", "--no-frames", "--script",
                     script(home, "go to the tray"))
    no_traceback(run)
    assert run.returncode == 1 and run.stderr == ""
    reasons = [e["reason"] for e in events(run) if e["type"] == "rejected"]
    assert reasons == ["pose 'tray' is outside the arm's limits: base 200.0 deg exceeds its limit 85.0 deg by "
                       "115.0 deg"]


def test_two_names_that_normalise_to_one_are_reported_with_path_and_line_not_merged(home) -> None:
    config, poses = poses_config(home, '# my poses\n[poses]\n"Pose One" = [0, 90, -90, 0, 0, 30]\n'
                                       'tray = [10, 90, -90, 0, 0, 30]\n"pose  one" = [0, 80, -90, 0, 0, 30]\n')
    line = one_line_error(armconsole(home, "--config", config, "config", "--check"))
    assert (f'{poses}:5: pose "pose  one" is the same name as "Pose One" (line 3) once case, Unicode form and '
            f'spaces are normalised; rename or delete one of them') in line
    run = armconsole(home, "--config", config, "run", "--headless", "--no-frames", "--script",
                     script(home, "go to the tray"))
    no_traceback(run)
    errors = [e["message"] for e in events(run) if e["type"] == "error"]
    assert errors and errors[0].startswith(f'{poses}:5: pose "pose  one" is the same name as "Pose One"')
    assert not poses.exists() and list(home.glob("poses.toml.corrupt-*"))  # moved aside, as every broken file


def test_nfc_and_nfd_spellings_in_a_file_are_reported_with_their_code_points(home) -> None:
    config, poses = poses_config(home, '[poses]\n"\\u00e9" = [0, 90, -90, 0, 0, 30]\n'
                                       '"e\\u0301" = [0, 80, -90, 0, 0, 30]\n')
    line = one_line_error(armconsole(home, "--config", config, "config", "--check"))
    assert f'{poses}:3: pose "e\\u0301" is the same name as "\\u00e9" (line 2)' in line


def test_a_failed_save_from_a_script_is_reported_as_the_scripts(home) -> None:
    blocker = write(home / "not_a_folder", "")
    config = write(home / "config.toml", f'[poses]\nfile = "{blocker / "poses.toml"}"\n')
    run = armconsole(home, "--config", config, "--sim", "--headless", "--no-frames", "--script",
                     script(home, "save this as pose three"))
    no_traceback(run)
    assert run.returncode == 1 and run.stderr == ""
    rejected = [e for e in events(run) if e["type"] == "rejected"]
    assert [(e["source"], e["text"]) for e in rejected] == [("script", "save this as pose three")]
    assert f"cannot write the pose file: {blocker} is a file, not a folder" in rejected[0]["reason"]


# ---------------------------------------------------------------------------------------------------------
# rows: the console's own options without `run`


def test_the_consoles_options_work_without_run(home) -> None:
    run = armconsole(home, "--sim", "--headless", "--no-frames", "--script", script(home, "open the gripper"))
    no_traceback(run)
    assert run.returncode == 0, run.stderr
    assert [e["name"] for e in events(run) if e["type"] == "intent"] == ["gripper"]
    nowhere = "/dev/ttyNO_SUCH_PORT"
    run = armconsole(home, "--port", nowhere, "--headless", "--script", script(home, "open the gripper"))
    no_traceback(run)
    assert "unrecognized arguments" not in run.stderr
    assert run.returncode == 2  # headless: no arm, nothing executed
    assert any(e["type"] == "error" and nowhere in e["message"] for e in events(run))
    help_text = armconsole(home, "--sim", "--help")
    assert help_text.returncode == 0 and "usage: armconsole run" in help_text.stdout


# ---------------------------------------------------------------------------------------------------------
# the property: any TOML value for any key, never a traceback


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif " " <= ch <= "~":
            out.append(ch)
        else:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else f"\\U{ord(ch):08x}")
    return '"' + "".join(out) + '"'


def toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (dt.datetime, dt.date, dt.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALARS = (st.booleans() | st.integers(-2**63, 2**63 - 1) | st.floats(allow_nan=True, allow_infinity=True)
           | TEXT | st.sampled_from(["on", "off", "auto", "ssc32", "binary", "ctrl+c", "f12", "q", ""])
           | st.datetimes(timezones=st.none() | st.just(dt.timezone.utc)) | st.dates() | st.times())
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(TEXT, inner, max_size=3),
                      max_leaves=8)


def every_key() -> list[tuple[str, str]]:
    """(table header, key) for every setting, per joint for the joint tables, and each entry of a table
    setting (max_speed_deg_s.base, tui.keys.estop, ...)."""
    config = Config()
    out = []
    for section in dataclasses.fields(Config):
        if section.name == "source":
            continue
        value = getattr(config, section.name)
        if section.name in PER_JOINT_TABLES:
            out += [(f"{section.name}.{joint}", f.name) for joint in JOINTS
                    for f in dataclasses.fields(value[joint])]
            continue
        for f in dataclasses.fields(value):
            out.append((section.name, f.name))
            entries = getattr(value, f.name)
            if isinstance(entries, dict):
                out += [(f"{section.name}.{f.name}", key) for key in (list(entries) or ["estop", "home", "nope"])]
    return out


KEYS = every_key()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(picks=st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3))
def test_any_toml_value_for_any_key_is_a_clean_check_never_a_traceback(picks) -> None:
    tables: dict[str, list[str]] = {}
    for (table, key), value in picks:
        tables.setdefault(table, []).append(f"{_toml_string(key)} = {toml_value(value)}")
    text = "".join(f"[{table}]\n" + "\n".join(lines) + "\n" for table, lines in tables.items())
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "config.toml"
        path.write_text(text, encoding="utf-8")
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(["--config", str(path), "config", "--check"])  # anything but UserError escapes
    lines = err.getvalue().splitlines()
    if status == 0:
        assert lines == [], text
    else:
        assert status == 1 and len(lines) == 1, (text, err.getvalue())
        assert lines[0].startswith(f"armconsole: error: {path}: "), (text, lines)


def test_every_key_is_covered_by_the_property() -> None:
    tables = {table.split(".")[0] for table, _ in KEYS}
    assert tables == {f.name for f in dataclasses.fields(Config)} - {"source"}
    assert ("servo.gripper", "center_us") in KEYS and ("motion.max_speed_deg_s", "wrist") in KEYS
    assert ("tui.keys", "estop") in KEYS
