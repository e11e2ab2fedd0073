"""Acceptance tests: the outside checks of issues 2-7, run as a user runs the program.

Every test here is black-box: it starts the installed CLI (``python -m console ...``) in a subprocess, from
a scratch working directory, with a fresh ``XDG_CONFIG_HOME`` / ``XDG_DATA_HOME`` so no user state leaks in
or out, and asserts the exact contract the issue text states: command names, JSON keys, exit statuses,
event types, the pty path of ``sim``, and what README.md claims. Nothing is mocked: speech comes from
espeak-ng through the real recognizer, the arm is the real firmware core (firmware/build/armsim) on a pty.

Where the code and an issue disagree, the test asserts the issue (and the disagreement is reported to the
lead); it is never weakened to match the code. Layer-internal details (how a rejection is worded, which
voice a clip uses) are left to each layer's own tests.
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from tests.fixtures.sim_arm import shared_cpu_config
from tests.helpers import REPO, in_ci, require_tool, wait_until

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")
VENV_PYTHON = REPO / ".venv" / "bin" / "python"
PYTHON = str(VENV_PYTHON) if VENV_PYTHON.exists() else sys.executable
ARMSIM = REPO / "firmware" / "build" / "armsim"


# ---------------------------------------------------------------------------------------------------------
# running the program


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    """A scratch user: empty config and data dirs, and a working directory outside the repository."""
    root = tmp_path_factory.mktemp("acceptance_user")
    for sub in ("config", "data", "cwd"):
        (root / sub).mkdir()
    return root


def user_env(home: Path, **extra: str) -> dict[str, str]:
    outside = ("ARMCONSOLE_CONFIG", "VOSK_MODEL_PATH", "MAKEFLAGS", "MFLAGS", "MAKELEVEL")  # not a user's
    env = {k: v for k, v in os.environ.items() if k not in outside}
    env.update(XDG_CONFIG_HOME=str(home / "config"), XDG_DATA_HOME=str(home / "data"), PYTHONUNBUFFERED="1")
    env.update(extra)
    return env


def cli(home: Path, *args: str, timeout: float = 60, **env: str) -> subprocess.CompletedProcess:
    """``python -m console ARGS`` as a user would run it (never from the repository directory).

    Its own process group, so a run that hangs is killed with the simulated arm it started."""
    argv = [PYTHON, "-m", "console", *map(str, args)]
    with subprocess.Popen(argv, cwd=home / "cwd", env=user_env(home, **env), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, start_new_session=True) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail(f"`armconsole {' '.join(argv[3:])}` did not finish within {timeout} s")
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


def spawn(home: Path, *args: str, **popen) -> subprocess.Popen:
    """A long-running ``python -m console ARGS`` with SIGINT at its default (a shell's ``&`` ignores it)."""
    return subprocess.Popen(
        [PYTHON, "-m", "console", *map(str, args)],
        cwd=home / "cwd",
        env=user_env(home),
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **popen,
    )


def one_json_object(proc: subprocess.CompletedProcess) -> dict:
    """``--json`` output is one JSON object on stdout (issue 2)."""
    text = proc.stdout.strip()
    assert text, f"nothing on stdout; stderr: {proc.stderr!r}"
    value = json.loads(text)  # fails if there is more than one object or any other text
    assert isinstance(value, dict), f"stdout is not one JSON object: {text[:200]!r}"
    return value


def json_lines(text: str) -> list[dict]:
    events = []
    for line in text.splitlines():
        if line.strip():
            value = json.loads(line)
            assert isinstance(value, dict), f"line is not a JSON object: {line[:200]!r}"
            events.append(value)
    return events


def assert_clean_failure(proc: subprocess.CompletedProcess, *must_name: str) -> None:
    """A user-fixable problem: non-zero exit, a message on stderr naming what is wrong, no traceback."""
    assert proc.returncode != 0, f"exit status 0; stdout {proc.stdout[:300]!r}"
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip(), "no message on stderr"
    for word in must_name:
        assert word in proc.stderr, f"{word!r} not named in stderr: {proc.stderr!r}"


def is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def assert_pulses_by_joint(pulses: object, where: str) -> None:
    assert isinstance(pulses, dict), f"{where}: pulses_us is not an object: {pulses!r}"
    assert set(pulses) == set(JOINTS), f"{where}: pulses_us keys {sorted(pulses)} != {sorted(JOINTS)}"
    for name, value in pulses.items():
        assert isinstance(value, int) and not isinstance(value, bool), f"{where}: {name} pulse {value!r} not int"


def children_of(pid: int) -> list[int]:
    """Every descendant process of pid (from /proc), so a test can check that none outlives its parent."""
    found: list[int] = []
    pending = [pid]
    while pending:
        current = pending.pop()
        try:
            tasks = os.listdir(f"/proc/{current}/task")
        except FileNotFoundError:
            continue
        for task in tasks:
            try:
                kids = Path(f"/proc/{current}/task/{task}/children").read_text().split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            for kid in map(int, kids):
                if kid not in found:
                    found.append(kid)
                    pending.append(kid)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def wait_gone(pids: list[int], timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = [p for p in pids if alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    return [p for p in pids if alive(p)]


@pytest.fixture(scope="module")
def armsim() -> Path:
    """The simulated arm must be built (``make -C firmware virtual``, which ``make test`` does first)."""
    from tests.fixtures.sim_arm import build_armsim

    return build_armsim()


@pytest.fixture(scope="module")
def defaults(home) -> dict:
    """The default config, read through the CLI itself (``config --print-default``)."""
    proc = cli(home, "config", "--print-default")
    assert proc.returncode == 0, proc.stderr
    return tomllib.loads(proc.stdout)


# ---------------------------------------------------------------------------------------------------------
# issue 2: ik, fk, config


def test_ik_json_has_joints_pulses_and_tip(home):
    proc = cli(home, "ik", "200", "50", "100", "--pitch", "-45", "--json")
    assert proc.returncode == 0, proc.stderr
    out = one_json_object(proc)
    assert set(out["joints"]) == set(JOINTS)
    assert all(is_number(v) for v in out["joints"].values())
    assert_pulses_by_joint(out["pulses_us"], "ik")
    tip = out["tip"]
    for key, want in {"x": 200, "y": 50, "z": 100, "pitch": -45}.items():
        assert math.isclose(tip[key], want, abs_tol=1e-3), (key, tip)
    assert "error" not in out
    plain = cli(home, "ik", "200", "50", "100", "--pitch", "-45")
    assert plain.returncode == 0
    for name in JOINTS:
        assert re.search(rf"{name}\b.*\b{out['pulses_us'][name]}\b", plain.stdout), f"{name} pulse not shown"


def test_ik_then_fk_gives_back_the_target_and_the_same_pulses(home):
    """The two commands agree with each other: fk(ik(p)) == p, and the same angles give the same pulses."""
    target = {"x": 180.0, "y": -60.0, "z": 120.0, "pitch": -30.0}
    ik = one_json_object(cli(home, "ik", "180", "-60", "120", "--pitch", "-30", "--roll", "20", "--json"))
    j = ik["joints"]
    assert math.isclose(j["wrist_rotate"], 20.0, abs_tol=1e-6), "the roll input is the wrist_rotate angle"
    fk = one_json_object(
        cli(home, "fk", *(f"{j[n]:.9f}" for n in JOINTS[:5]), "--json")
    )
    for key, want in target.items():
        assert math.isclose(fk["tip"][key], want, abs_tol=1e-3), (key, fk["tip"])
    for name in JOINTS[:5]:
        assert fk["pulses_us"][name] == ik["pulses_us"][name], name


def test_fk_follows_the_documented_angle_convention(home, defaults):
    """Shoulder 45 up, elbow -45 (ulna horizontal), wrist 0: the tip is out along +x at shoulder height +
    l1 sin 45; base 90 turns the same arm onto +y (counter-clockwise positive)."""
    arm = defaults["arm"]
    d1, l1, l2, l3 = arm["d1"], arm["l1"], arm["l2"], arm["l3"]
    out = one_json_object(cli(home, "fk", "0", "45", "-45", "0", "0", "--json"))
    reach = l1 * math.cos(math.radians(45)) + l2 + l3
    assert math.isclose(out["tip"]["x"], reach, abs_tol=1e-3), out["tip"]
    assert math.isclose(out["tip"]["y"], 0.0, abs_tol=1e-3), out["tip"]
    assert math.isclose(out["tip"]["z"], d1 + l1 * math.sin(math.radians(45)), abs_tol=1e-3), out["tip"]
    assert math.isclose(out["tip"]["pitch"], 0.0, abs_tol=1e-6), out["tip"]
    assert set(out["joints"]) == set(JOINTS)
    assert_pulses_by_joint(out["pulses_us"], "fk")

    turned = one_json_object(cli(home, "fk", "60", "45", "-45", "0", "0", "--json"))["tip"]
    assert math.isclose(turned["x"], reach * math.cos(math.radians(60)), abs_tol=1e-3), turned
    assert math.isclose(turned["y"], reach * math.sin(math.radians(60)), abs_tol=1e-3), turned

    down = one_json_object(cli(home, "fk", "0", "90", "-90", "-90", "0", "--json"))["tip"]
    assert math.isclose(down["pitch"], -90.0, abs_tol=1e-6), "wrist -90 from a horizontal ulna points down"
    assert math.isclose(down["z"], d1 + l1 - l3, abs_tol=1e-3), down


@pytest.mark.parametrize(
    "args",
    [
        ("500", "0", "100"),  # out of reach
        ("150", "0", "-20", "--pitch", "-90"),  # below the table
        ("-100", "0", "100"),  # behind the shoulder
    ],
    ids=["unreachable", "below_table", "behind"],
)
def test_ik_rejection_exits_2_with_the_reason(home, args):
    plain = cli(home, "ik", *args)
    assert plain.returncode == 2, (plain.returncode, plain.stdout, plain.stderr)
    assert "Traceback" not in plain.stderr
    assert re.search(r"\d", plain.stderr), f"the reason should say by how much: {plain.stderr!r}"
    as_json = cli(home, "ik", *args, "--json")
    assert as_json.returncode == 2, as_json.stderr
    out = one_json_object(as_json)
    assert isinstance(out.get("error"), str) and out["error"], out
    assert "joints" not in out and "pulses_us" not in out, "a rejected target must not come with angles"


def _readme() -> str:
    return (REPO / "README.md").read_text()


def test_readme_ik_example_is_what_the_program_prints(home):
    readme = _readme()
    match = re.search(r"\$ armconsole (ik [^\n]*--json)\n(\{.*?\}\})\n", readme, re.S)
    assert match, "README.md should show `armconsole ik ... --json` with its output"
    shown = json.loads(match.group(2).replace("\n", ""))
    actual = one_json_object(cli(home, *match.group(1).split()))
    assert actual["pulses_us"] == shown["pulses_us"]
    for name in JOINTS:
        assert math.isclose(actual["joints"][name], shown["joints"][name], abs_tol=1e-5), name
    for key in ("x", "y", "z", "pitch"):
        assert math.isclose(actual["tip"][key], shown["tip"][key], abs_tol=1e-5), key

    rejected = re.search(r"\$ armconsole (ik [^\n]*?)\n(armconsole: [^#\n]*?)\s+# exit status (\d)", readme)
    assert rejected, "README.md should show a rejected ik target and its exit status"
    proc = cli(home, *rejected.group(1).split())
    assert proc.returncode == int(rejected.group(3))
    assert rejected.group(2).strip() in proc.stderr


def test_config_print_default_is_a_commented_valid_file_of_the_defaults(home, tmp_path):
    proc = cli(home, "config", "--print-default")
    assert proc.returncode == 0, proc.stderr
    parsed = tomllib.loads(proc.stdout)
    for section in ("arm", "joints", "servo", "link", "voice", "motion", "poses", "speech", "tui"):
        assert section in parsed, f"README's [{section}] section is missing from --print-default"
    assert set(parsed["joints"]) == set(JOINTS)
    comments = [line for line in proc.stdout.splitlines() if line.lstrip().startswith("#")]
    assert len(comments) >= 20, "the default file should be commented"

    path = tmp_path / "config.toml"
    path.write_text(proc.stdout)
    check = cli(home, "--config", path, "config", "--check")
    assert check.returncode == 0, check.stderr
    with_file = one_json_object(cli(home, "--config", path, "fk", "0", "45", "-45", "0", "0", "--json"))
    without = one_json_object(cli(home, "fk", "0", "45", "-45", "0", "0", "--json"))
    assert with_file == without


def test_config_is_found_by_option_env_and_xdg_in_that_order(home, tmp_path):
    """--config PATH, else $ARMCONSOLE_CONFIG, else $XDG_CONFIG_HOME/armconsole/config.toml (issue 2, README)."""
    def x_with(*args: str, **env: str) -> float:
        return one_json_object(cli(home, *args, "fk", "0", "0", "0", "0", "0", "--json", **env))["tip"]["x"]

    base = x_with()
    short, shorter = tmp_path / "short.toml", tmp_path / "shorter.toml"
    short.write_text("[arm]\nl3 = 100.0\n")
    shorter.write_text("[arm]\nl3 = 90.0\n")
    assert math.isclose(x_with("--config", str(short)) - base, 100.0 - 107.95, abs_tol=1e-3)
    assert math.isclose(x_with(ARMCONSOLE_CONFIG=str(short)) - base, 100.0 - 107.95, abs_tol=1e-3)
    assert math.isclose(
        x_with("--config", str(shorter), ARMCONSOLE_CONFIG=str(short)) - base, 90.0 - 107.95, abs_tol=1e-3
    ), "--config must win over $ARMCONSOLE_CONFIG"
    xdg = tmp_path / "xdg"
    (xdg / "armconsole").mkdir(parents=True)
    (xdg / "armconsole" / "config.toml").write_text("[arm]\nl3 = 100.0\n")
    assert math.isclose(x_with(XDG_CONFIG_HOME=str(xdg)) - base, 100.0 - 107.95, abs_tol=1e-3)


def test_config_path_names_the_file_in_use(home, tmp_path):
    mine = tmp_path / "mine.toml"
    expected_default = home / "config" / "armconsole" / "config.toml"
    assert cli(home, "config", "--path").stdout.strip() == str(expected_default)
    assert cli(home, "config", "--path", ARMCONSOLE_CONFIG=str(mine)).stdout.strip() == str(mine)
    assert cli(home, "--config", str(mine), "config", "--path").stdout.strip() == str(mine)


@pytest.mark.parametrize(
    "text, key",
    [
        ("[arm\nl3 = 100\n", None),  # syntax error: the file (and line) is named
        ("[arm]\nforearm = 100\n", "forearm"),  # unknown key
        ('[arm]\nl3 = "long"\n', "l3"),  # wrong type
        ("[link]\nbaud = 1234\n", "baud"),  # out of range
    ],
    ids=["syntax", "unknown_key", "wrong_type", "out_of_range"],
)
def test_bad_config_is_named_with_its_key_and_exits_non_zero(home, tmp_path, text, key):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    names = ("broken.toml",) + ((key,) if key else ())
    for args in (("config", "--check"), ("fk", "0", "90", "-90", "0", "0", "--json")):
        proc = cli(home, "--config", path, *args)
        assert_clean_failure(proc, *names)
        assert not proc.stdout.strip().startswith("{"), "no result from a config that cannot be used"
    if key == "baud":
        assert "1234" in proc.stderr and "expected" in proc.stderr, proc.stderr


# ---------------------------------------------------------------------------------------------------------
# issue 5: say, listen, models

SAY_CASES = [
    ("open the gripper", "gripper", {"action": "open"}),
    ("close the claw", "gripper", {"action": "close"}),
    ("please open the hand", "gripper", {"action": "open"}),
    ("turn the base left thirty five degrees", "jog", {"joint": "base", "direction": "left", "degrees": 35}),
    ("rotate the waist right ten degrees", "jog", {"joint": "base", "direction": "right", "degrees": 10}),
    ("raise the shoulder fifteen degrees", "jog", {"joint": "shoulder", "direction": "up", "degrees": 15}),
    ("lower the elbow by five degrees", "jog", {"joint": "elbow", "direction": "down", "degrees": 5}),
    ("move left two centimeters", "move", {"direction": "left", "mm": 20}),
    ("move up ten millimeters", "move", {"direction": "up", "mm": 10}),
    ("move forward fifty millimeters please", "move", {"direction": "forward", "mm": 50}),
    ("move back three centimeters", "move", {"direction": "back", "mm": 30}),
    ("move to x two hundred y zero z one hundred", "move_to", {"x": 200, "y": 0, "z": 100}),
    ("go to pose two", "goto_pose", {"pose": "2"}),
    ("save pose one", "save_pose", {"pose": "1"}),
    ("pick it up", "action", {"name": "pick"}),
    ("put it down", "action", {"name": "place"}),
    ("grip it", "action", {"name": "grip"}),
    ("hold it", "action", {"name": "hold"}),
    ("let go", "action", {"name": "release"}),
    ("do a dance", "action", {"name": "dance"}),
    ("wave hello", "action", {"name": "wave"}),
    ("go home", "action", {"name": "home"}),
    ("park", "action", {"name": "park"}),
    ("speed fifty percent", "speed", {"percent": 50}),
    ("faster", "speed", {"change": "faster"}),
    ("slower", "speed", {"change": "slower"}),
    ("stop", "stop", {}),
    ("emergency stop", "emergency_stop", {}),
    ("resume", "resume", {}),
    ("status", "status", {}),
]


LISTEN_SAY_CASES = [("start listening", "on"), ("stop listening", "off")]


def _readme_spoken_examples() -> list[str]:
    """The sentences README.md's introduction quotes as spoken commands: ("open the gripper", ...)."""
    match = re.search(r"Spoken commands \(([^)]*)\)", (REPO / "README.md").read_text())
    return re.findall(r'"([^"]+)"', match.group(1)) if match else []


README_SPOKEN = _readme_spoken_examples()


@pytest.fixture(scope="module")
def said(home) -> dict[str, subprocess.CompletedProcess]:
    """Every `say` sentence below, run a few at a time (each is a separate process start)."""
    from concurrent.futures import ThreadPoolExecutor

    texts = [case[0] for case in SAY_CASES] + [case[0] for case in LISTEN_SAY_CASES] + README_SPOKEN
    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(zip(texts, pool.map(lambda text: cli(home, "say", text, "--json"), texts)))


@pytest.mark.parametrize("text, name, slots", SAY_CASES, ids=[c[0] for c in SAY_CASES])
def test_say_gives_the_canonical_intent_and_slots(said, text, name, slots):
    proc = said[text]
    assert proc.returncode == 0, proc.stderr
    out = one_json_object(proc)
    assert out["type"] == "intent"
    assert out["name"] == name
    assert out["slots"] == slots  # numbers compare equal only as JSON numbers, never as strings
    assert is_number(out["confidence"]) and 0 <= out["confidence"] <= 1


@pytest.mark.parametrize("text, state", LISTEN_SAY_CASES)
def test_say_listen_intent_carries_on_or_off(said, text, state):
    """The issue names the slot values (on | off) but not the slot's key."""
    out = one_json_object(said[text])
    assert out["type"] == "intent" and out["name"] == "listen", out
    assert list(out["slots"].values()) == [state], out


@pytest.mark.parametrize("text", README_SPOKEN or ["<none found>"])
def test_readme_spoken_examples_are_commands(said, text):
    assert README_SPOKEN, "README.md's introduction should quote spoken commands"
    out = one_json_object(said[text])
    assert out["type"] == "intent", f"README.md calls {text!r} a spoken command; say gives {out}"


def test_say_rejects_what_is_not_a_command(home):
    proc = cli(home, "say", "make me a sandwich", "--json")
    out = one_json_object(proc)
    assert out["type"] == "rejected"
    assert out["text"] == "make me a sandwich"
    assert isinstance(out["reason"], str) and out["reason"]
    assert proc.returncode != 0, "`say` help documents exit 1 for a rejection"


# Clean speech, the default espeak-ng voice at 140 words/min: each clip, its canonical intent and slots.
SPOKEN = {
    "open": ("open the gripper", "gripper", {"action": "open"}),
    "close": ("close the gripper", "gripper", {"action": "close"}),
    "turn": ("turn the base left thirty degrees", "jog", {"joint": "base", "direction": "left", "degrees": 30}),
    "shoulder": ("raise the shoulder fifteen degrees", "jog",
                 {"joint": "shoulder", "direction": "up", "degrees": 15}),
    "pose": ("go to pose two", "goto_pose", {"pose": "2"}),
    "up": ("move up two centimeters", "move", {"direction": "up", "mm": 20}),
    "home": ("go home", "action", {"name": "home"}),
}
OUT_OF_GRAMMAR = {"junk": "the weather is lovely in spring"}


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> dict[str, Path]:
    """Spoken commands made with espeak-ng (its native 22.05 kHz, and converted to 16 kHz mono with sox)."""
    espeak = require_tool("espeak-ng")
    sox = require_tool("sox")
    folder = tmp_path_factory.mktemp("acceptance_clips")
    sentences = {key: spec[0] for key, spec in SPOKEN.items()} | OUT_OF_GRAMMAR | {"estop": "emergency stop"}
    clips: dict[str, Path] = {}
    for key, sentence in sentences.items():
        raw = folder / f"{key}_22k.wav"
        subprocess.run([espeak, "-v", "en-us", "-s", "140", "-w", str(raw), sentence], check=True)
        clips[f"{key}_22k"] = raw
        clips[key] = folder / f"{key}.wav"
        subprocess.run([sox, "-R", str(raw), "-r", "16000", "-c", "1", "-b", "16", str(clips[key])], check=True)
    clips["noise"] = folder / "noise.wav"
    subprocess.run(
        [sox, "-R", "-n", "-r", "16000", "-c", "1", "-b", "16", str(clips["noise"]), "synth", "2", "pinknoise",
         "vol", "0.1"],
        check=True,
    )
    return clips


LISTENED = [*SPOKEN, "open_22k", "estop", *OUT_OF_GRAMMAR, "noise"]


@pytest.fixture(scope="module")
def listened(home, clips) -> tuple[subprocess.CompletedProcess, list[dict]]:
    """One `listen --json` over every clip: the model is loaded once for all files."""
    proc = cli(home, "listen", *(clips[k] for k in LISTENED), "--json", timeout=180)
    return proc, json_lines(proc.stdout)


def lines_of(listened, clips, clip: str) -> list[dict]:
    return [line for line in listened[1] if line.get("file") == str(clips[clip])]


def test_listen_json_lines_carry_file_type_text_confidence_and_time(listened, clips):
    proc, lines = listened
    assert proc.returncode == 0, proc.stderr
    assert lines, "no output"
    files = {str(clips[k]) for k in LISTENED}
    for line in lines:
        assert line.get("file") in files, line
        assert line.get("type") in ("partial", "final", "intent", "rejected"), line
        assert is_number(line.get("confidence")), line
        assert is_number(line.get("audio_time")), f"the time in the audio is missing: {line}"
        if line["type"] == "intent":
            assert isinstance(line.get("name"), str) and isinstance(line.get("slots"), dict), line
        if line["type"] in ("partial", "final"):
            assert isinstance(line.get("text"), str), line
    spoken = files - {str(clips["noise"])}  # noise may rightly produce nothing at all
    assert spoken <= {line["file"] for line in lines}, "every spoken file gets its own lines"


def test_listen_recognizes_most_clean_spoken_commands(listened, clips):
    """Most clean espeak commands come out as their intents (the benchmark measures the real rate: espeak is
    the hardest voice family for pocketsphinx, DESIGN.md section 6). A miss must be a rejection, never another
    command: the next test holds that strictly."""
    misses = []
    for clip in [*SPOKEN, "open_22k"]:
        _, name, slots = SPOKEN[clip.removesuffix("_22k")]
        mine = lines_of(listened, clips, clip)
        intents = [(i["name"], i["slots"]) for i in mine if i["type"] == "intent"]
        if intents != [(name, slots)]:
            misses.append((clip, [line["text"] for line in mine if line["type"] == "final"], intents))
    total = len(SPOKEN) + 1
    assert len(misses) <= 3, f"only {total - len(misses)} of {total} recognized; misses: {misses}"
    assert "open" not in {m[0] for m in misses} and "open_22k" not in {m[0] for m in misses}, misses


def wrong_commands(listened, clips, clip: str) -> list[tuple]:
    """Intents that would move the arm otherwise than said. One that carries a read-back question offering
    what was said ("did you say fifty two, not fifteen?") moves nothing unless the operator says yes."""
    said, name, slots = SPOKEN[clip.removesuffix("_22k")]
    return [(said, line["text"], line["name"], line["slots"])
            for line in lines_of(listened, clips, clip)
            if line["type"] == "intent" and (line["name"], line["slots"]) != (name, slots)
            and not any(f"not {word}" in line.get("check", "") for word in said.split())]


def test_listen_never_turns_clean_speech_into_a_wrong_command(listened, clips):
    """A rejection is a miss; a different command is what moves the arm wrongly (goal: <= 1% wrong)."""
    wrong = [w for clip in [*SPOKEN, "open_22k"] for w in wrong_commands(listened, clips, clip)]
    assert not wrong, f"said -> heard, intent: {wrong}"


def test_listen_reads_back_fifteen_degrees_heard_as_fifty_two(listened, clips):
    """F1: espeak's "fifteen" is heard as "fifty two" by both decoders; the intent asks before it moves."""
    jogs = [line for line in lines_of(listened, clips, "shoulder") if line["type"] == "intent"]
    assert jogs and all("not fifteen" in line.get("check", "") or line["slots"]["degrees"] == 15 for line in jogs), jogs
    assert all(line.get("check") for line in jogs), "a spoken amount with a twin is read back"


def test_listen_acts_on_emergency_stop_before_the_utterance_ends(listened, clips):
    mine = lines_of(listened, clips, "estop")
    stops = [line for line in mine if line["type"] == "intent" and line["name"] == "emergency_stop"]
    finals = [line for line in mine if line["type"] == "final"]
    assert stops, f"no emergency_stop intent: {mine[-3:]}"
    assert mine.index(stops[0]) < (mine.index(finals[0]) if finals else len(mine)), "acted only on the final"
    if finals:
        assert stops[0]["audio_time"] < finals[0]["audio_time"]


@pytest.mark.parametrize("clip", [*OUT_OF_GRAMMAR, "noise"])
def test_listen_does_not_force_out_of_grammar_audio_onto_a_command(listened, clips, clip):
    intents = [line for line in lines_of(listened, clips, clip) if line["type"] == "intent"]
    assert not intents, f"{clip}: forced onto a command: {intents}"


def test_listen_missing_file_is_a_clean_error(home, tmp_path):
    proc = cli(home, "listen", tmp_path / "nope.wav", "--json")
    assert_clean_failure(proc, "nope.wav")


def test_listen_vosk_without_a_model_says_what_to_do(home, clips):
    proc = cli(home, "listen", clips["open"], "--backend", "vosk", "--json")
    assert_clean_failure(proc, "model")


def test_models_lists_the_recognizers(home):
    proc = cli(home, "models")
    assert proc.returncode == 0, proc.stderr
    assert "pocketsphinx" in proc.stdout.lower()
    assert "vosk" in proc.stdout.lower()
    as_json = one_json_object(cli(home, "models", "--json"))
    assert "pocketsphinx" in json.dumps(as_json) and "vosk" in json.dumps(as_json)


# ---------------------------------------------------------------------------------------------------------
# issue 4: ports, sim


def test_ports_lists_or_explains(home):
    proc = cli(home, "ports")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip(), "ports should list ports or say there are none"
    assert "Traceback" not in proc.stderr


def test_ports_json_is_one_json_object(home):
    """Issue 2 and README: "`--json` output is one JSON object on stdout" (for every command that has it)."""
    proc = cli(home, "ports", "--json")
    assert proc.returncode == 0, proc.stderr
    one_json_object(proc)


def _start_sim(home: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    proc = spawn(home, "sim", *extra, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    ready, _, _ = select.select([proc.stdout], [], [], 15)
    if not ready:
        proc.kill()
        pytest.fail("`armconsole sim` printed nothing within 15 s")
    return proc, proc.stdout.readline().strip()


def test_sim_prints_a_pty_a_serial_client_can_drive_and_stops_on_sigint(home, armsim):
    import serial

    proc, path = _start_sim(home)
    try:
        assert re.fullmatch(r"/dev/pts/\d+", path), f"first stdout line should be the pty path, got {path!r}"
        helpers = children_of(proc.pid)
        with serial.Serial(path, 115200, timeout=2) as port:
            port.write(b"VER\r")
            assert re.fullmatch(rb"ARMFW \d+\.\d+\.\d+\+([0-9a-f]{8}|unknown)\r", port.read_until(b"\r")), \
                "VER answers its version and git revision"
            port.write(b"#0P1230 #1P3000 #2P100\r")  # no T: applied at once, and bytes are handled in order
            port.write(b"QP0 QP1 QP2 Q\r")
            assert list(port.read(4)) == [123, 250, 50, ord(".")], "exact pulse, clamped to 500-2500, idle"
            port.write(b"#3P2000T1000 Q\r")
            assert port.read(1) == b"+", "Q answers + while moving"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0, proc.stderr.read()
        assert not wait_gone(helpers, 5), "the simulated arm outlived `armconsole sim`"
        assert not os.path.exists(path), "the pty is gone after SIGINT"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


# ---------------------------------------------------------------------------------------------------------
# issue 7: run --headless --script / --wav


def headless(home: Path, tmp_path: Path, *args: str, script: list[str] | None = None, timeout: float = 120,
             **env: str):
    if script is not None:
        path = tmp_path / "script.txt"
        path.write_text("\n".join(script) + "\n")
        args = (*args, "--script", str(path))
    proc = cli(home, "run", "--headless", *args, timeout=timeout, **env)
    return proc, json_lines(proc.stdout)


def assert_event_contract(events: list[dict]) -> None:
    assert events, "no events"
    for event in events:
        assert isinstance(event.get("type"), str), event
        assert is_number(event.get("t")), f"event without a time: {event}"
        if event["type"] in ("frame", "state"):
            assert_pulses_by_joint(event.get("pulses_us"), event["type"])


def of_type(events: list[dict], kind: str) -> list[dict]:
    return [e for e in events if e["type"] == kind]


SCRIPT = ["open the gripper", "turn the base left thirty degrees", "close the gripper"]


@pytest.fixture(scope="module")
def script_run(home, tmp_path_factory, armsim):
    """The default run: no port configured, so the simulated arm is started (README, issue 4)."""
    return headless(home, tmp_path_factory.mktemp("script"), script=SCRIPT)


def test_headless_script_exits_0_and_every_event_has_type_and_time(script_run):
    proc, events = script_run
    assert proc.returncode == 0, (proc.stderr, [e for e in events if e["type"] in ("error", "rejected")])
    assert "Traceback" not in proc.stderr
    assert_event_contract(events)
    kinds = {e["type"] for e in events}
    for needed in ("intent", "plan", "frame", "state"):
        assert needed in kinds, f"no {needed!r} event"


def test_headless_default_is_the_simulated_arm_on_a_pty(script_run):
    """No port configured: the simulated arm is started and the link comes up on its pty (issue 4)."""
    _, events = script_run
    links = of_type(events, "link")
    assert links, "no link events"
    for link in links:
        for key in ("state", "stats", "port", "board"):
            assert key in link, f"link event without {key!r}: {link}"
    up = [link for link in links if link["state"] == "up"]
    assert up and re.fullmatch(r"/dev/pts/\d+", up[0]["port"] or ""), links[:2]


def test_headless_events_carry_the_documented_fields(script_run):
    """docs/ARCHITECTURE.md's event payloads (what the TUI and outside scripts read)."""
    _, events = script_run
    fields = {
        "intent": {"name", "slots", "confidence", "source", "text"},
        "plan": {"description", "steps"},
        "progress": {"label", "fraction"},
        "state": {"joints", "targets", "pulses_us", "tip", "moving", "estopped"},
    }
    for event in events:
        missing = fields.get(event["type"], set()) - set(event)
        assert not missing, f"{event['type']} event without {sorted(missing)}: {event}"


def test_headless_script_runs_each_line_in_order_after_the_previous_motion(script_run, defaults):
    _, events = script_run
    intents = of_type(events, "intent")
    assert [i.get("text") for i in intents] == SCRIPT
    assert [i["name"] for i in intents] == ["gripper", "jog", "gripper"]
    positions = [events.index(i) for i in intents]
    for before, after in zip(positions, positions[1:]):
        states = of_type(events[before:after], "state")
        assert states and states[-1]["moving"] is False, "a line started before the previous motion ended"
    # what reached the wire: gripper opened, base turned, gripper closed, in that order
    frames_between = [of_type(events[a:b], "frame") for a, b in zip(positions, positions[1:] + [len(events)])]
    assert all(frames_between), "every line's motion should stream frames"
    first = of_type(events, "state")[0]["pulses_us"]
    opened, turned, closed = (f[-1]["pulses_us"] for f in frames_between)
    assert opened["gripper"] != first["gripper"] and opened["base"] == first["base"]
    assert turned["base"] != opened["base"] and turned["gripper"] == opened["gripper"]
    assert closed["gripper"] != turned["gripper"] and closed["base"] == turned["base"]
    for frames in frames_between:
        for frame in frames:
            assert all(500 <= us <= 2500 for us in frame["pulses_us"].values()), frame


def test_headless_frames_are_exactly_what_the_arm_received(home, tmp_path, armsim):
    """`--port` to a separately started `armconsole sim --debug`: the firmware's own output log ends on the
    pulses of the last frame event (default channel map: channel = joint index)."""
    sim = spawn(home, "sim", "--debug", stdout=subprocess.PIPE, stderr=open(tmp_path / "sim.log", "w"))
    try:
        ready, _, _ = select.select([sim.stdout], [], [], 15)
        assert ready, "`armconsole sim` printed no pty path"
        path = sim.stdout.readline().strip()
        config = shared_cpu_config(tmp_path / "config.toml")
        proc, events = headless(home, tmp_path, "--port", path, script=SCRIPT[:2], ARMCONSOLE_CONFIG=str(config))
        assert proc.returncode == 0, proc.stderr
        assert_event_contract(events)
        last = of_type(events, "frame")[-1]["pulses_us"]
        wanted = "pulses=" + ",".join(str(last[name]) for name in JOINTS)

        def logged() -> list[str]:
            lines = [line for line in (tmp_path / "sim.log").read_text().splitlines() if line.startswith("frame=")]
            return lines if lines and lines[-1].endswith(wanted) else []

        wait_until(logged, 10, "the firmware's log reached the last frame's pulses")
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(10)
        sim.stdout.close()
    outputs = [line for line in (tmp_path / "sim.log").read_text().splitlines() if line.startswith("frame=")]
    assert outputs, "armsim --debug logged no output"
    pulses = [int(v) for v in outputs[-1].split("pulses=")[1].split(",")]
    assert pulses == [last[name] for name in JOINTS], (outputs[-1], last)


def test_headless_script_with_a_line_it_cannot_understand_exits_non_zero_and_does_not_move(home, tmp_path, armsim):
    proc, events = headless(home, tmp_path, "--sim", script=["make me a sandwich"])
    assert proc.returncode != 0
    assert_event_contract(events)
    assert [e.get("text") for e in of_type(events, "rejected")] == ["make me a sandwich"]
    assert not of_type(events, "plan")
    start = of_type(events, "state")[0]["pulses_us"]
    assert all(f["pulses_us"] == start for f in of_type(events, "frame")), "the arm moved on a rejection"


def test_headless_script_with_an_unreachable_target_exits_non_zero(home, tmp_path, armsim):
    script = ["open the gripper", "move to x three hundred fifty y zero z three hundred"]
    proc, events = headless(home, tmp_path, "--sim", script=script)
    assert proc.returncode != 0, "a line that was not executed must make the run fail"
    assert_event_contract(events)
    intents = of_type(events, "intent")
    assert [i["name"] for i in intents] == ["gripper", "move_to"], "both lines are understood"
    second = events.index(intents[1])
    assert of_type(events[second:], "rejected") or of_type(events[second:], "error"), "the refusal is an event"
    assert not of_type(events[second:], "plan"), "an unreachable target gets no plan"
    opened = of_type(events[:second], "frame")[-1]["pulses_us"]
    assert all(f["pulses_us"] == opened for f in of_type(events[second:], "frame")), "moved toward it"


def test_headless_missing_script_is_a_clean_error(home, tmp_path):
    proc = cli(home, "run", "--headless", "--script", tmp_path / "nope.txt")
    assert_clean_failure(proc, "nope.txt")


@pytest.mark.parametrize("clip", ["open", "open_22k"], ids=["16kHz", "22kHz"])
def test_headless_wav_flows_from_speech_to_the_wire(home, tmp_path, clips, armsim, clip):
    proc, events = headless(home, tmp_path, "--wav", str(clips[clip]))
    assert_event_contract(events)
    assert proc.returncode == 0, [e for e in events if e["type"] in ("transcript", "rejected", "error")][-3:]
    assert of_type(events, "transcript")
    intents = of_type(events, "intent")
    assert [(i["name"], i["slots"]) for i in intents] == [("gripper", {"action": "open"})]
    start = of_type(events, "state")[0]["pulses_us"]["gripper"]
    assert of_type(events, "frame")[-1]["pulses_us"]["gripper"] != start, "the gripper pulse should change"


def test_headless_wav_out_of_grammar_moves_nothing(home, tmp_path, clips, armsim):
    proc, events = headless(home, tmp_path, "--wav", str(clips["junk"]))
    assert_event_contract(events)
    assert proc.returncode != 0, "a file that gave no command was not executed"
    assert not of_type(events, "intent") and not of_type(events, "plan")


def test_headless_poses_round_trip_through_the_xdg_data_file(home, tmp_path, armsim):
    """Issue 6: named poses live in a human-editable file in the XDG data dir (README: poses.toml)."""
    data = tmp_path / "data"
    script = tmp_path / "poses.txt"
    script.write_text("turn the base left twenty degrees\nsave pose one\ngo home\ngo to pose one\n")
    proc = cli(home, "run", "--headless", "--script", script, XDG_DATA_HOME=str(data), timeout=120)
    events = json_lines(proc.stdout)
    assert proc.returncode == 0, [e for e in events if e["type"] in ("rejected", "error")]
    assert_event_contract(events)
    poses_file = data / "armconsole" / "poses.toml"
    assert poses_file.exists(), f"no pose file; data dir holds {[str(p) for p in data.rglob('*')]}"
    poses = tomllib.loads(poses_file.read_text())
    saved = poses.get("poses", {}).get("1")
    assert saved is not None, poses
    angles = saved if isinstance(saved, list) else [saved[name] for name in JOINTS]
    assert math.isclose(angles[0], 20.0, abs_tol=0.5), angles
    intents = of_type(events, "intent")
    turned = of_type(events[: events.index(intents[1])], "frame")[-1]["pulses_us"]
    homed = of_type(events[: events.index(intents[3])], "frame")[-1]["pulses_us"]
    back = of_type(events, "frame")[-1]["pulses_us"]
    assert homed["base"] != turned["base"] and back == turned, "go to pose one returns to the saved pulses"


def test_a_corrupt_pose_file_is_reported_and_moved_aside_not_overwritten(home, tmp_path, armsim):
    data = tmp_path / "data"
    (data / "armconsole").mkdir(parents=True)
    broken = "version = 1\n[poses]\n1 = [20.0, 90.0\n"
    (data / "armconsole" / "poses.toml").write_text(broken)
    script = tmp_path / "save.txt"
    script.write_text("save pose two\n")
    proc = cli(home, "run", "--headless", "--script", script, XDG_DATA_HOME=str(data), timeout=120)
    assert "Traceback" not in proc.stderr
    said = proc.stderr + " ".join(e.get("message", "") for e in json_lines(proc.stdout) if e["type"] == "error")
    assert "poses.toml" in said and re.search(r"poses\.toml:\d+|line \d+", said), f"path and line: {said!r}"
    kept = [p for p in (data / "armconsole").iterdir() if p.read_text() == broken]
    assert kept, "the corrupt file's content must survive somewhere"


def test_headless_port_that_does_not_exist_names_it_and_exits_non_zero(home, tmp_path):
    proc, events = headless(home, tmp_path, "--port", "/dev/ttyNOPE42", script=["open the gripper"], timeout=60)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    said = proc.stderr + " ".join(e.get("message", "") for e in events if e["type"] == "error")
    assert "/dev/ttyNOPE42" in said, said
    assert not of_type(events, "plan"), "nothing is planned without an arm"


# ---------------------------------------------------------------------------------------------------------
# README truth, make run / make test


def _readme_commands() -> list[tuple[str, list[str]]]:
    rows = []
    for line in _readme().splitlines():
        match = re.match(r"\|\s*`(armconsole[^`]*)`\s*\|", line)
        if match:
            words = match.group(1).split()
            sub = words[1] if len(words) > 1 and re.match(r"[a-z]", words[1]) else None
            rows.append((sub, sorted(set(re.findall(r"--[a-z][a-z-]*", match.group(1))))))
    return rows


def test_readme_lists_the_issues_commands():
    subs = {sub for sub, _ in _readme_commands()}
    assert {"run", "ik", "fk", "say", "listen", "models", "ports", "sim", "config"} <= subs, subs


@pytest.mark.parametrize(
    "sub, options", _readme_commands(), ids=[s or "armconsole" for s, _ in _readme_commands()]
)
def test_every_readme_command_exists_with_its_options(home, sub, options):
    proc = cli(home, *([sub] if sub else []), "--help")
    assert proc.returncode == 0, proc.stderr
    for option in options:
        assert option in proc.stdout, f"README shows {option} for `armconsole {sub or ''}`"


def test_python_m_console_is_the_armconsole_script(home):
    script = Path(PYTHON).parent / "armconsole"
    assert script.exists(), "the console script `armconsole` is installed beside the interpreter"
    via_script = subprocess.run([str(script), "--help"], capture_output=True, text=True, env=user_env(home))
    assert via_script.returncode == 0
    assert via_script.stdout == cli(home, "--help").stdout


def test_readme_links_point_to_files_that_exist():
    missing = [
        target
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", _readme())
        if not (REPO / target).exists()
    ]
    assert not missing, f"README.md links to missing files: {missing}"


def test_make_test_and_make_run_do_what_the_readme_says():
    require_tool("make")
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    test = subprocess.run(["make", "-n", "-C", str(REPO), "--no-print-directory", "test"],
                          capture_output=True, text=True, timeout=60, env=env)
    assert test.returncode == 0, test.stderr
    assert "pytest" in test.stdout and "firmware" in test.stdout, test.stdout[-500:]
    assert "sim/run.py" in test.stdout or " sim" in test.stdout, "make test runs the gpsim scenarios"
    run = subprocess.run(["make", "-n", "-C", str(REPO), "--no-print-directory", "run"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert run.returncode == 0, run.stderr
    assert "armconsole" in run.stdout


DEMO_DIR = REPO / "console" / "tui" / "demo"
LOG_DECISION = re.compile(r"\b\d+\.\d\d (intent|rejected) (.*)")  # the event log's "12.34 intent jog ..." lines


def _tmux(socket: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["tmux", "-L", socket, *args], capture_output=True, text=True, timeout=20)


def test_make_run_shows_the_demo_chain_and_a_closed_terminal_stops_it(home, armsim):
    """`make run` in a real terminal (tmux, 120x40): with no microphone the bundled demo recordings go
    through the real recognizer, so the screen shows what was heard, the intent, and the joints/pulses on the
    simulated arm (issue 7). Killing the terminal (as an SSH drop does) ends the console and its arm."""
    require_tool("make")
    require_tool("tmux")
    stale = subprocess.run(["make", "-q", "-C", str(REPO), ".venv/.installed-stamp"], capture_output=True,
                           env=user_env(home))
    if stale.returncode != 0 and not in_ci():
        pytest.skip("the shared .venv is not up to date: `make run` would reinstall it")
    clips = sorted(DEMO_DIR.glob("*.wav"))
    assert clips, "no bundled demo recordings"
    socket = f"acceptance-{os.getpid()}"
    env = user_env(home, TERM="xterm-256color")
    started = subprocess.run(
        ["tmux", "-L", socket, "-f", "/dev/null", "new-session", "-d", "-x", "120", "-y", "40", "-s", "arm",
         # "; exit" keeps the shell alive as the session leader, as the user's login shell is
         f"cd {REPO} && make --no-print-directory run; exit $?"],
        env=env, capture_output=True, text=True, timeout=20,
    )
    assert started.returncode == 0, started.stderr
    family: list[int] = []
    screen = ""
    try:
        pane = int(_tmux(socket, "display-message", "-p", "-t", "arm", "#{pane_pid}").stdout.strip())
        deadline = time.monotonic() + 45
        while time.monotonic() < deadline:
            time.sleep(1)
            family = list(dict.fromkeys([*family, pane, *children_of(pane)]))
            screen = _tmux(socket, "capture-pane", "-p", "-t", "arm").stdout
            decisions = [m.group(1) for m in re.finditer(LOG_DECISION, screen)]
            enough = decisions.count("intent") > len(clips) / 2 and re.search(r"\b\d+\.\d\d plan: ", screen)
            if enough or len(decisions) >= len(clips) or not alive(pane):
                break
        assert any("armsim" in Path(f"/proc/{p}/cmdline").read_text(errors="replace")
                   for p in family if alive(p)), f"no simulated arm running under `make run`:\n{screen}"
        for word in ("base", "shoulder", "elbow", "wrist", "gripper", "heard"):
            assert word in screen, f"{word!r} not on the console screen:\n{screen}"
        heard = [m.group(2) for m in re.finditer(LOG_DECISION, screen) if m.group(1) == "intent"]
        refused = [m.group(2) for m in re.finditer(LOG_DECISION, screen) if m.group(1) == "rejected"]
        # The demo may include a clip that is deliberately not a command (to show a refusal), so the bar is
        # "most recordings become intents and get planned", not "all of them".
        plans = re.findall(r"\b\d+\.\d\d plan: ", screen)
        assert len(heard) > len(clips) / 2 and plans, (
            f"most of the {len(clips)} demo recordings should reach an intent and a plan; intents {heard}, "
            f"rejections {refused}:\n{screen}"
        )
    finally:
        _tmux(socket, "kill-server")  # the terminal goes away: the shell and its job get SIGHUP
        left = wait_gone(family, 15)
        _kill_all(left)
    assert not left, "processes outlived the closed terminal"


def _kill_all(pids: list[int]) -> None:
    """Never leave a console, an armsim or a recognizer behind, whatever the test found."""
    for pid in pids:
        for kid in children_of(pid):
            if kid not in pids:
                pids.append(kid)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
