"""One owner per arm: a second console on the same port is told who owns it; a dead owner's lock is taken over.

Real parts only: the simulated arm on a pty, pyserial opening it (``exclusive=True``), the lock files of
console/link/port_lock.py, and other processes as the second console or the dead owner.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from console.link.port_lock import LOCK_DIR_ENV, PortInUse, PortLock, lock_path
from console.link.serial_link import ArmLink, LinkState
from tests.helpers import REPO, wait_until
from tests.link_helpers import running_link


@pytest.fixture(autouse=True)
def lock_dir(tmp_path, monkeypatch):
    path = tmp_path / "locks"
    monkeypatch.setenv(LOCK_DIR_ENV, str(path))
    return path


async def test_a_second_link_on_the_same_arm_is_refused_naming_the_owner(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as first:
        assert first.state == LinkState.UP
        second = ArmLink(arm.path, 115200)
        with pytest.raises(PortInUse) as err:
            await second.run()
        message = str(err.value)
        assert f"the arm on {arm.path} is in use by process {os.getpid()} (started at " in message
        assert err.value.owner is not None and err.value.owner.pid == os.getpid()
        assert first.state == LinkState.UP, "the owner keeps its arm"
    # The owner closed: the lock is free and the next console connects.
    async with running_link(arm.path) as after:
        assert after.state == LinkState.UP


async def test_the_stable_link_and_its_pty_share_one_lock(sim_arm_factory, tmp_path):
    arm = sim_arm_factory(link=tmp_path / "ttyARM")
    assert lock_path(str(arm.link)) == lock_path(os.path.realpath(arm.link))
    async with running_link(str(arm.link)):
        with pytest.raises(PortInUse):
            await ArmLink(os.path.realpath(arm.link), 115200).run()


async def test_a_terminal_console_on_an_owned_arm_exits_with_the_owners_name(sim_arm_factory, tmp_path, lock_dir):
    """The second console is another process (``armconsole run --headless``, what a terminal runs)."""
    arm = sim_arm_factory()
    script = tmp_path / "script.txt"
    script.write_text("home\n")
    env = {**os.environ, LOCK_DIR_ENV: str(lock_dir), "XDG_CONFIG_HOME": str(tmp_path / "cfg"),
           "XDG_DATA_HOME": str(tmp_path / "data")}
    async with running_link(arm.path) as first:
        result = subprocess.run(
            [sys.executable, "-m", "console", "run", "--headless", "--no-frames", "--port", arm.path,
             "--script", str(script)],
            capture_output=True, text=True, cwd=REPO, env=env, timeout=120,
        )
        assert result.returncode != 0
        assert f"the arm on {arm.path} is in use by process {os.getpid()} (started at " in result.stdout + result.stderr
        assert first.state == LinkState.UP


def test_a_lock_left_by_a_killed_console_is_taken_over(sim_arm_factory, lock_dir):
    arm = sim_arm_factory()
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from console.link.port_lock import PortLock; "
         "lock = PortLock.acquire(sys.argv[1]); print('held', flush=True); sys.stdin.read()", arm.path],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=REPO,
        env={**os.environ, LOCK_DIR_ENV: str(lock_dir)},
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(PortInUse, match=f"in use by process {holder.pid} "):
            PortLock.acquire(arm.path)
        holder.send_signal(signal.SIGKILL)  # no clean-up at all: the file still names it
        holder.wait(10)
        assert json.loads(lock_path(arm.path).read_text())["pid"] == holder.pid
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait()
    with PortLock.acquire(arm.path) as lock:
        assert lock.previous is not None and lock.previous.pid == holder.pid, "the stale owner was noticed"
        assert json.loads(lock_path(arm.path).read_text())["pid"] == os.getpid()
    assert lock_path(arm.path).read_text() == "", "released: the file names nobody"


async def test_a_stale_lock_does_not_stop_a_link(sim_arm_factory, lock_dir):
    """A lock file naming a dead process (no flock held) is no obstacle for the engine's link."""
    arm = sim_arm_factory()
    path = lock_path(arm.path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path.write_text(json.dumps({"pid": dead.pid, "started": "2000-01-01 00:00:00", "port": arm.path}))
    async with running_link(arm.path) as link:
        assert link.state == LinkState.UP
        wait_until(lambda: json.loads(path.read_text())["pid"] == os.getpid(), 5, "the lock names us")


def test_network_urls_take_no_lock():
    assert lock_path("socket://localhost:7000") is None
    assert PortLock.acquire("loop://") is None
