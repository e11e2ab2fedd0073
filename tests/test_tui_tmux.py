"""The console in a real terminal: `armconsole run` inside tmux, keys by send-keys, the screen by capture-pane.

This is the newcomer's `make run` on a machine without a microphone: the real
engine, the real simulated arm (armsim), and the bundled demo recordings
played through the real recognizer. Then keys as an operator types them, the
e-stop, and finally the terminal hanging up (SIGHUP, as a dropped SSH session
sends), which must end the console and, through its shutdown, the simulator.

A private tmux server (-L) keeps the test away from anyone's tmux sessions.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tests.fixtures.sim_arm import build_armsim
from tests.helpers import REPO, require_tool, wait_until

pytestmark = [pytest.mark.timeout(180), pytest.mark.slow]

WIDTH, HEIGHT = 120, 40


class Tmux:
    def __init__(self, tmux: str) -> None:
        self.tmux = tmux
        self.socket = f"armconsole-test-{uuid.uuid4().hex[:8]}"
        self.session = "console"

    def run(self, *args: str) -> str:
        return subprocess.run([self.tmux, "-L", self.socket, *args], check=True, capture_output=True,
                              text=True).stdout

    def start(self, command: str, env: dict[str, str]) -> None:
        """Run command in a WIDTH x HEIGHT pane. COLUMNS/LINES are dropped: a terminal size inherited
        from the test runner's environment would override the pane's real size."""
        exports = " ".join(f"{k}={v}" for k, v in env.items())
        self.run("new-session", "-d", "-x", str(WIDTH), "-y", str(HEIGHT), "-s", self.session,
                 f"cd {REPO} && exec env -u COLUMNS -u LINES {exports} {command}")

    def screen(self) -> str:
        return self.run("capture-pane", "-p", "-t", self.session)

    def keys(self, *keys: str) -> None:
        self.run("send-keys", "-t", self.session, *keys)

    def pane_pid(self) -> int:
        return int(self.run("display-message", "-p", "-t", self.session, "#{pane_pid}").strip())

    def wait_for(self, pattern: str, timeout: float = 20.0) -> str:
        last = [""]

        def shown() -> str | None:
            last[0] = self.screen()
            return last[0] if re.search(pattern, last[0]) else None

        return wait_until(shown, timeout, lambda: f"{pattern!r} appeared; the screen was:\n{last[0]}", 0.2)

    def kill(self) -> None:
        subprocess.run([self.tmux, "-L", self.socket, "kill-server"], capture_output=True)
        # tmux leaves the socket file behind; it is ours, remove it
        folder = Path(os.environ.get("TMUX_TMPDIR", "/tmp")) / f"tmux-{os.getuid()}"
        (folder / self.socket).unlink(missing_ok=True)


def descendants(pid: int) -> list[int]:
    """Every process below pid (the console's armsim among them), from /proc."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            children = (task / "children").read_text().split() if (task / "children").exists() else []
            for child in map(int, children):
                found.append(child)
                todo.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(")")[-1].split()[0] != "Z"


def joint_row(screen: str, label: str) -> str:
    return next(line for line in screen.splitlines() if line.lstrip().startswith(label))


@pytest.fixture
def tmux(tmp_path):
    session = Tmux(require_tool("tmux"))
    yield session
    session.kill()


def test_the_console_in_tmux_shows_live_values_and_stops_the_arm_when_the_terminal_closes(tmux, tmp_path) -> None:
    build_armsim()
    for name in ("cfg", "data"):
        (tmp_path / name).mkdir()
    config = tmp_path / "config.toml"
    config.write_text(f'[poses]\nfile = "{tmp_path / "poses.toml"}"\n')  # everything else: the defaults
    armconsole = Path(sys.executable).with_name("armconsole")
    tmux.start(f"{armconsole} --config {config} run",
               {"XDG_CONFIG_HOME": tmp_path / "cfg", "XDG_DATA_HOME": tmp_path / "data", "TERM": "xterm-256color"})

    # The no-microphone demo: the bundled recordings go through the real recognizer into the panels.
    # (Which words come out is the recognizer's business, tested in test_tui_pilot; here: the chain runs.)
    screen = tmux.wait_for(r"■ up .*\(simulated arm\)", 30)
    assert "Joints" in screen and "Voice" in screen and "Intent" in screen and "Log" in screen
    screen = tmux.wait_for(r"heard +(?!no command heard yet)\S|✗ rejected", 40)
    assert re.search(r"in \d+B/\d+f", screen)  # live link counters
    screen = tmux.wait_for(r"demo finished", 120)  # every clip played and its command ran

    # A jog key moves the base by one step (5 degrees by default) from where the demo left it.
    before = float(joint_row(screen, "base").split()[1].rstrip("→"))
    tmux.keys("q")
    tmux.wait_for(rf"base +{re.escape(f'{before + 5:+.1f}')} ", 10)

    # A typed command, as it would be spoken.
    tmux.keys(":")
    time.sleep(0.5)  # as a person would: the command line takes the focus, then the words
    tmux.keys("-l", "open the gripper")
    tmux.wait_for(r"\n open the gripper *\n", 5)  # on the command line, not acted on as keys
    tmux.keys("Enter")
    tmux.wait_for(r"✓ gripper[^\n]*\n[^\n]*action=open", 10)

    # The e-stop key, then resume.
    tmux.keys("C-c")
    tmux.wait_for(r"E-STOP", 5)
    tmux.keys("Escape", "C-r")
    tmux.wait_for(r"■ ready", 5)

    # The terminal hangs up (SIGHUP, as when an SSH session drops). It goes to the console alone, so
    # the simulated arm ending too proves the console's own shutdown stopped it.
    console = tmux.pane_pid()  # the pane runs the console itself (exec)
    family = [console, *descendants(console)]
    assert len(family) >= 2, "expected the console and its armsim"
    os.kill(console, signal.SIGHUP)
    wait_until(lambda: not any(alive(pid) for pid in family), 15,
               lambda: f"every process ended with the terminal; alive: {[pid for pid in family if alive(pid)]}", 0.1)
