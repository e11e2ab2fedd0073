"""The terminal going away leaves the arm safe, even when no SIGHUP reaches the console.

``HangupGuard`` is tested on a real pty whose master is closed (what sshd or tmux does when the session
dies), and the whole console in tmux behind a session leader that swallows the hangup (as ``make run`` does):
the console must notice the dead terminal itself, stop the engine (which ends its simulated arm) and exit.
"""

from __future__ import annotations

import asyncio
import os
import pty
import subprocess
import sys

from console.tui.hangup import HangupGuard
from tests.helpers import REPO, require_tool, wait_until, wait_until_async


async def test_a_closed_terminal_stops_the_engine_before_the_ui_exits():
    master, slave = pty.openpty()
    calls: list[str] = []

    async def safe_stop() -> None:
        calls.append("stop")

    guard = HangupGuard(safe_stop, lambda: calls.append("exit"), tty_fd=slave)
    guard.install()
    try:
        # A stretch in which nothing may happen: the guard checks the terminal every POLL_S (0.5 s), and no
        # event marks a check that found it alive.
        await asyncio.sleep(0.7)
        assert calls == [], "a live terminal is left alone"
        os.close(master)
        await wait_until_async(lambda: "exit" in calls, 5, "the guard stopped the engine and exited the UI")
        assert calls == ["stop", "exit"] and guard.reason == "terminal gone"
    finally:
        guard.close()
        os.close(slave)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = open(f"/proc/{pid}/stat").read().split(")")[-1].split()[0]
    return state != "Z"


def test_console_behind_a_leader_that_swallows_sighup_still_stops_the_arm(tmp_path):
    require_tool("tmux")
    socket = f"armconsole-hup-{os.getpid()}"
    leader = ("import signal, subprocess, sys, time; signal.signal(signal.SIGHUP, signal.SIG_IGN); "
              "subprocess.call(sys.argv[1:]); time.sleep(60)")
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "cfg"), "XDG_DATA_HOME": str(tmp_path / "data"),
           "TERM": "xterm-256color"}
    env.pop("MAKEFLAGS", None)
    command = [sys.executable, "-c", leader, sys.executable, "-m", "console"]
    subprocess.run(["tmux", "-L", socket, "new-session", "-d", "-x", "100", "-y", "30",
                    subprocess.list2cmdline(command)], check=True, env=env, cwd=REPO)
    leader_pid = console_pid = sim_pid = None
    try:
        leader_pid = int(subprocess.run(["tmux", "-L", socket, "list-panes", "-F", "#{pane_pid}"],
                                        capture_output=True, text=True, check=True).stdout.split()[0])
        def console_and_sim() -> tuple[int, int] | None:
            for console in _children(leader_pid)[:1]:
                sims = [p for p in _children(console) if "armsim" in open(f"/proc/{p}/cmdline").read()]
                return (console, sims[0]) if sims else None
            return None

        console_pid, sim_pid = wait_until(console_and_sim, 60, "the console started its simulated arm", 0.3)
        wait_until(lambda: "simulated arm" in subprocess.run(["tmux", "-L", socket, "capture-pane", "-p"],
                                                             capture_output=True, text=True).stdout,
                   60, "the console's screen showed the simulated arm up", 0.3)
        subprocess.run(["tmux", "-L", socket, "kill-server"], check=False)
        wait_until(lambda: not (_alive(console_pid) or _alive(sim_pid)), 10,
                   lambda: f"the console (alive: {_alive(console_pid)}) and its simulated arm (alive: "
                           f"{_alive(sim_pid)}) ended: an arm outliving the console means the engine never stopped",
                   0.2)
        assert not _alive(sim_pid), "the simulated arm outlived the console: the engine never stopped"
        assert not _alive(console_pid), "the console kept running with no terminal"
    finally:
        subprocess.run(["tmux", "-L", socket, "kill-server"], capture_output=True)
        for pid in (sim_pid, console_pid, leader_pid):
            if pid is not None:
                with __import__("contextlib").suppress(ProcessLookupError):
                    os.kill(pid, 9)


async def test_a_served_console_whose_server_is_gone_stops_the_engine():
    """In a browser there is no terminal: a console of `armconsole serve` watches its parent instead."""
    calls: list[str] = []

    async def safe_stop() -> None:
        calls.append("stop")

    # A parent pid that is not ours stands for "the server died and we were re-parented".
    guard = HangupGuard(safe_stop, lambda: calls.append("exit"), tty_fd=None, parent_pid=os.getppid() + 1_000_000)
    guard._tty_fd = None  # no terminal in a served console
    guard.install()
    try:
        await wait_until_async(lambda: "exit" in calls, 5, "the guard stopped the engine and exited the UI")
        assert calls == ["stop", "exit"] and guard.reason == "server gone"
    finally:
        guard.close()
