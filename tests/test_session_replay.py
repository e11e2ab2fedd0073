"""Session recording and replay, end to end (issue 15 section 2): a scripted headless session on the
simulated arm is recorded by the real CLI, then replayed as JSON and in the TUI pilot.

What must hold: the replay shows what the live run showed (the same intents, the final pulses and link
counters), and a replay touches no arm: no port or pty is opened, no simulated arm is started.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from console.config import Config
from console.session import store
from tests.helpers import REPO, wait_until_async

pytestmark = pytest.mark.timeout(180)

SCRIPT = ["open the gripper", "move up 20 millimeters", "turn the base left 15 degrees", "close the gripper",
          "make me a sandwich", "go home"]
SIZE = (140, 44)


def cli(state: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, XDG_STATE_HOME=str(state), XDG_DATA_HOME=str(state / "data"),
               XDG_CONFIG_HOME=str(state / "config"))
    env.pop("ARMCONSOLE_CONFIG", None)
    return subprocess.run([sys.executable, "-m", "console", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env=env)


def lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, armsim_binary: Path) -> dict:
    """One real headless session on the simulated arm, with its live output and its log."""
    state = tmp_path_factory.mktemp("session_state")
    script = state / "script.txt"
    script.write_text("\n".join(SCRIPT) + "\n")
    proc = cli(state, "run", "--headless", "--sim", "--keep-going", "--script", str(script))
    assert proc.returncode == 1, proc.stderr  # the sandwich line is refused, the others run
    logs = sorted((state / "armconsole" / "sessions").glob("*.jsonl"))
    assert len(logs) == 1, logs
    return {"state": state, "live": lines(proc.stdout), "log": logs[0]}


def without_time(events: list[dict], type_: str) -> list[dict]:
    return [{k: v for k, v in e.items() if k != "t"} for e in events if e["type"] == type_]


def test_the_log_holds_the_runs_events_with_a_header(recorded: dict) -> None:
    header = json.loads(recorded["log"].read_text().splitlines()[0])
    assert header["type"] == "session" and header["format"] == 1 and header["sim"] is True
    assert header["config_digest"] == store.config_digest(Config())  # no config file: the defaults
    assert recorded["log"].name.endswith(f"-{header['pid']}.jsonl")
    contents = store.load(recorded["log"])
    assert contents.skipped == []
    live, replayed = recorded["live"], contents.events
    for type_ in ("intent", "rejected", "plan", "state", "link", "done", "estop", "error"):
        assert without_time(replayed, type_) == without_time(live, type_), type_
    # Frames are thinned (10 a second of 50), and the last one is always kept.
    live_frames, kept = without_time(live, "frame"), without_time(replayed, "frame")
    assert 0 < len(kept) < len(live_frames) and kept[-1] == live_frames[-1]


def test_replay_json_prints_the_recorded_events_and_filters_by_type(recorded: dict) -> None:
    proc = cli(recorded["state"], "replay", recorded["log"].name, "--json", "--type", "intent,rejected")
    assert proc.returncode == 0, proc.stderr
    events = lines(proc.stdout)
    assert {e["type"] for e in events} == {"intent", "rejected"}
    live = [e for e in recorded["live"] if e["type"] in ("intent", "rejected")]
    assert [{k: v for k, v in e.items() if k != "t"} for e in events] == \
        [{k: v for k, v in e.items() if k != "t"} for e in live]
    everything = lines(cli(recorded["state"], "replay", str(recorded["log"]), "--json").stdout)
    final = [e for e in everything if e["type"] == "state"][-1]
    assert final["pulses_us"] == [e for e in recorded["live"] if e["type"] == "state"][-1]["pulses_us"]
    assert [e for e in everything if e["type"] == "link"][-1]["stats"] == \
        [e for e in recorded["live"] if e["type"] == "link"][-1]["stats"]


def test_sessions_lists_the_log_with_its_commands_and_length(recorded: dict) -> None:
    proc = cli(recorded["state"], "sessions", "--json")
    assert proc.returncode == 0, proc.stderr
    (row,) = lines(proc.stdout)
    intents = [e for e in recorded["live"] if e["type"] == "intent"]
    assert row["name"] == recorded["log"].name and row["commands"] == len(intents) == 5
    assert row["errors"] == 0 and row["skipped"] == 0 and row["length_s"] > 1
    table = cli(recorded["state"], "sessions").stdout
    assert recorded["log"].name in table and "commands" in table


def test_a_corrupt_line_in_the_middle_is_skipped_and_counted(recorded: dict, tmp_path: Path) -> None:
    text = recorded["log"].read_text().splitlines()
    middle = len(text) // 2
    text[middle] = text[middle][: len(text[middle]) // 2]  # cut, as a crash or a full disk leaves it
    text.insert(middle + 1, "\x00\x00 not json {")
    damaged = tmp_path / "damaged.jsonl"
    damaged.write_text("\n".join(text) + "\n")
    proc = cli(recorded["state"], "replay", str(damaged), "--json")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert f"skipped 2 unreadable line(s) (line {middle + 1}, {middle + 2})" in proc.stderr
    events = lines(proc.stdout)
    assert [e["name"] for e in events if e["type"] == "intent"] == \
        [e["name"] for e in recorded["live"] if e["type"] == "intent"] or len(events) == len(text) - 2
    assert events[-1]["type"] == "end"
    rows = lines(cli(recorded["state"], "sessions", "--json").stdout)
    assert rows  # the listing still works beside it


@pytest.mark.parametrize("case", ["missing", "newer", "not a log"])
def test_bad_files_are_one_clear_line(recorded: dict, tmp_path: Path, case: str) -> None:
    path = tmp_path / "x.jsonl"
    if case == "newer":
        path.write_text(json.dumps({"type": "session", "format": 99, "t": 0}) + "\n")
    elif case == "not a log":
        path.write_text("hello\n")
    proc = cli(recorded["state"], "replay", str(path), "--json")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    expected = {"missing": "no such session log", "newer": "written by a newer armconsole (format version 99",
                "not a log": "not an armconsole session log"}[case]
    assert expected in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def _open_ttys() -> set[str]:
    """Every pty or serial device this process holds open."""
    out = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith(("/dev/pts", "/dev/ptmx", "/dev/tty")):
            out.add(target)
    return out


def _children() -> set[str]:
    found = set()
    for task in os.listdir("/proc/self/task"):
        try:
            found |= set(Path(f"/proc/self/task/{task}/children").read_text().split())
        except OSError:
            pass
    return found


async def test_the_tui_replays_the_session_read_only(recorded: dict, console_config) -> None:
    from console.session.replay import READ_ONLY, ReplayEngine
    from console.tui.app import ArmConsoleApp
    from console.tui.widgets.joints import JointsPanel

    contents = store.load(recorded["log"])
    engine = ReplayEngine(console_config, contents, recorded["log"].name, speed=8.0)
    seen: list = []
    engine.subscribe(seen.append)
    ttys, children = _open_ttys(), _children()
    app = ArmConsoleApp(engine, config=console_config, demo=False)
    live = recorded["live"]
    final = [e for e in live if e["type"] == "state"][-1]
    async with app.run_test(size=SIZE) as pilot:
        await wait_until_async(lambda: engine.ended, 60, "the replay reached the end", pause=pilot.pause)
        await pilot.pause(0.1)
        assert [e.data["name"] for e in seen if e.type == "intent"] == \
            [e["name"] for e in live if e["type"] == "intent"]
        assert engine.state.pulses_us == final["pulses_us"]
        assert engine.state.link.stats == [e for e in live if e["type"] == "link"][-1]["stats"]
        assert engine.state.last_rejection["text"] == "make me a sandwich"
        # The panels show it: the joints panel prints the final base pulse.
        text = app.screen.query_one(JointsPanel).render_markup(engine.state, 80)
        assert str(final["pulses_us"]["base"]) in text
        # A motion key is refused with the reason shown, and nothing changes.
        before = dict(engine.state.pulses_us)
        assert not app.screen.active_bindings["q"].enabled, (app.screen.focused, app.screen.active_bindings["q"])
        await pilot.press("q", "o", "home", "C")  # C: the calibration screen would move servos
        await wait_until_async(lambda: any(READ_ONLY in str(n.message) for n in app._notifications), 3,
                               "the refusal to say why", pause=pilot.pause)
        assert engine.state.pulses_us == before
        assert type(app.screen).__name__ == "MainScreen", "no calibration screen over a replay"
        # Pause, seek back, step, change speed: the player follows the keys.
        await pilot.press("space")
        assert engine.paused
        end = engine.position_s
        await pilot.press("less_than_sign")
        assert engine.position_s == pytest.approx(max(0.0, end - 10.0))
        assert engine.state.last_rejection is None  # the state of then: nothing was refused yet
        shown = len(seen)
        await pilot.press("full_stop")
        assert engine.paused and len([e for e in seen[shown:] if e.type != "replay"]) == 1
        await pilot.press("X")
        assert engine.speed == 16.0
    assert _open_ttys() <= ttys, "the replay opened a pty or serial device"
    assert _children() <= children, "the replay started a process (the simulated arm?)"


async def test_replay_from_a_position_shows_the_state_of_then(recorded: dict, console_config) -> None:
    from console.session.replay import ReplayEngine

    contents = store.load(recorded["log"])
    intents = [e for e in contents.events if e["type"] == "intent"]
    at = float(intents[1]["t"]) + 0.001
    engine = ReplayEngine(console_config, contents, "x", start_s=at, paused=True)
    await engine.start()
    try:
        assert engine.state.last_intent["name"] == intents[1]["name"]
        assert engine.position_s == pytest.approx(at)
        states = [e for e in contents.events if e["type"] == "state" and e["t"] <= at]
        assert engine.state.pulses_us == states[-1]["pulses_us"]
    finally:
        await engine.shutdown()
