"""`armconsole run --headless`: the engine without a UI, JSON events on stdout, and its exit status.

Real parts end to end: the simulated arm (the firmware's C core on a pty), the real link, the grammar,
the planner and executor, and pocketsphinx for WAV input.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from console.arm import servo
from console.headless import run_headless
from tests.fixtures.engine import engine_config
from tests.fixtures.sim_arm import shared_cpu_config
from tests.helpers import REPO

pytestmark = pytest.mark.timeout(120)


def parse_lines(text: str) -> list[dict]:
    events = [json.loads(line) for line in text.splitlines() if line.strip()]
    for event in events:
        assert isinstance(event["type"], str) and isinstance(event["t"], float)
    return events


def run_cli(*args: str, timeout: float = 90, **extra_env: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, XDG_DATA_HOME=os.environ.get("PYTEST_TMP_XDG", "/tmp/armconsole-test-data"),
               **extra_env)
    return subprocess.run(
        [sys.executable, "-m", "console", "run", "--headless", *args],
        capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env,
    )


async def test_a_script_runs_to_completion_and_the_final_state_is_what_the_firmware_outputs(
    armsim_binary, tmp_path: Path
) -> None:
    script = tmp_path / "moves.txt"
    script.write_text("# a short session\nopen the gripper\n\nmove up 20 millimeters\nclose the gripper\n")
    out = io.StringIO()
    engines, sims = [], []

    def keep(engine) -> None:
        engines.append(engine)
        engine.subscribe(lambda event: engine.sim_arm and not sims and sims.append(engine.sim_arm))

    status = await run_headless(
        engine_config(tmp_path), script=script, out=out,
        on_engine=keep, engine_options={"sim_options": {"debug": True}},
    )
    events = parse_lines(out.getvalue())
    assert status == 0, [e for e in events if e["type"] in ("rejected", "error")]
    done = [e for e in events if e["type"] == "done"]
    assert [d["text"] for d in done] == ["open the gripper", "move up 20 millimeters", "close the gripper"]
    assert all(d["ok"] for d in done)
    assert [e["name"] for e in events if e["type"] == "intent"] == ["gripper", "move", "gripper"]
    # Lines ran in order, each after the previous motion: every plan starts after the previous done.
    plans = [e["t"] for e in events if e["type"] == "plan"]
    assert plans == sorted(plans) and all(p > d["t"] for p, d in zip(plans[1:], done))
    assert events[-1]["type"] == "summary" and events[-1]["exit"] == 0 and events[-1]["executed"] == 3
    # The final state is what went out on the wire, and what the firmware itself generated.
    engine = engines[0]
    final = [e for e in events if e["type"] == "state"][-1]
    frames = [e for e in events if e["type"] == "frame"]
    assert frames and final["pulses_us"] == frames[-1]["pulses_us"]
    assert engine.sim_arm is None  # stopped with the engine
    firmware = sims[0].last_pulses()  # the pulses the firmware generated last, from its own trace
    assert servo.pulses_by_joint(engine.model, firmware) == final["pulses_us"]
    gripper = engine.model.joint("gripper")
    assert final["pulses_us"]["gripper"] == servo.angle_to_pulse(gripper.servo, engine.model.gripper_closed_deg)


def test_a_line_that_is_not_understood_stops_the_run_with_a_nonzero_exit(tmp_path: Path) -> None:
    script = tmp_path / "bad.txt"
    script.write_text("open the gripper\nmake me a sandwich\nclose the gripper\n")
    result = run_cli("--script", str(script), "--no-frames")
    events = parse_lines(result.stdout)
    assert result.returncode == 1, result.stderr
    rejected = [e for e in events if e["type"] == "rejected"]
    assert rejected and rejected[0]["text"] == "make me a sandwich" and rejected[0]["reason"]
    assert [e["slots"] for e in events if e["type"] == "intent"] == [{"action": "open"}]  # nothing after it
    assert not any(e["type"] == "frame" for e in events)  # --no-frames
    assert events[-1]["type"] == "summary" and events[-1]["failed"] == 1


def test_keep_going_runs_the_rest_but_still_fails(tmp_path: Path) -> None:
    script = tmp_path / "bad.txt"
    script.write_text("turn the base up to the moon\nopen the gripper\n")
    result = run_cli("--script", str(script), "--no-frames", "--keep-going")
    events = parse_lines(result.stdout)
    assert result.returncode == 1
    assert [d["ok"] for d in events if d["type"] == "done"] == [False, True]


def test_a_wav_file_goes_through_the_real_recognizer(clips) -> None:
    clip = clips.clip("open the gripper")
    result = run_cli("--wav", str(clip), "--no-frames")
    events = parse_lines(result.stdout)
    assert result.returncode == 0, [e for e in events if e["type"] in ("rejected", "error")]
    finals = [e for e in events if e["type"] == "transcript" and e["kind"] == "final"]
    assert finals and "open the gripper" in finals[-1]["text"]
    intents = [e for e in events if e["type"] == "intent"]
    assert intents[0]["name"] == "gripper" and intents[0]["source"] == "voice"


def test_missing_script_is_a_clear_error(tmp_path: Path) -> None:
    result = run_cli("--script", str(tmp_path / "nope.txt"))
    assert result.returncode == 1
    assert "no such script file" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_stops_the_arm_and_exits(tmp_path: Path, signum: int, status: int) -> None:
    """SIGTERM (service stop) and SIGHUP (the terminal or SSH session went away) end the run safely."""
    script = tmp_path / "long.txt"
    script.write_text("speed 20 percent\nturn left 80 degrees\nturn right 80 degrees\n")
    env = dict(os.environ, XDG_DATA_HOME=str(tmp_path))
    proc = subprocess.Popen(
        [sys.executable, "-m", "console", "run", "--headless", "--script", str(script)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env,
    )
    assert proc.stdout is not None
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if json.loads(line)["type"] == "frame":
            break
    proc.send_signal(signum)
    rest, err = proc.communicate(timeout=30)
    events = parse_lines("".join(lines) + rest)
    assert proc.returncode == status, err
    assert any(e["type"] == "stopped" and e["source"] == "shutdown" for e in events)
    assert events[-1]["type"] == "summary" and events[-1]["exit"] == status
    link_states = [e["state"] for e in events if e["type"] == "link"]
    assert link_states[-1] == "disconnected"


def test_port_drives_a_board_on_that_port(sim_arm: str, tmp_path: Path) -> None:
    """--port: no simulator is started by the console; the given port (here a simulated board's pty) is used."""
    script = tmp_path / "s.txt"
    script.write_text("open the gripper\n")
    config = shared_cpu_config(tmp_path / "config.toml")
    result = run_cli("--port", sim_arm, "--script", str(script), "--no-frames", ARMCONSOLE_CONFIG=str(config))
    events = parse_lines(result.stdout)
    assert result.returncode == 0, [e for e in events if e["type"] in ("rejected", "error")]
    links = [e for e in events if e["type"] == "link"]
    assert links and all(e["port"] == sim_arm for e in links)


def test_a_port_that_does_not_exist_is_a_clear_error_and_exit_2(tmp_path: Path) -> None:
    script = tmp_path / "s.txt"
    script.write_text("open the gripper\n")
    result = run_cli("--port", str(tmp_path / "ttyNOPE"), "--script", str(script))
    events = parse_lines(result.stdout)
    assert result.returncode == 2
    errors = [e["message"] for e in events if e["type"] == "error"]
    assert any("does not exist" in m for m in errors), errors
    assert not any(e["type"] == "intent" for e in events)


async def test_a_script_of_refused_lines_lets_the_loop_run_between_lines(armsim_binary, tmp_path: Path) -> None:
    """Every refused line completes at once; without a yield between lines, 2,000 of them would hold the event
    loop (and the link's heartbeats with it) until the last. A probe task on the same loop counts its turns."""
    import asyncio

    script = tmp_path / "junk.txt"
    script.write_text("".join(f"wibble {n}\n" for n in range(2000)) + "x" * 1_000_000 + "\n")
    turns: list[int] = []
    seen_while_running: list[int] = []

    async def probe() -> None:
        while True:
            turns.append(1)
            await asyncio.sleep(0)

    def keep(engine) -> None:
        engine.subscribe(lambda event: event.type == "done" and seen_while_running.append(len(turns)))

    task = asyncio.create_task(probe())
    try:
        out = io.StringIO()
        status = await run_headless(engine_config(tmp_path), script=script, out=out, keep_going=True, on_engine=keep)
    finally:
        task.cancel()
    events = parse_lines(out.getvalue())
    assert status == 1 and events[-1]["type"] == "summary" and events[-1]["failed"] == 2001
    assert seen_while_running[-1] - seen_while_running[0] >= 2000  # the probe ran between every two lines
    too_long = [e for e in events if e["type"] == "rejected" and "too long to be a command" in e["reason"]]
    assert len(too_long) == 1 and len(too_long[0]["text"]) < 400
