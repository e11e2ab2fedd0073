"""The simulated arm dies with the console that started it, however the console ends (issue 11).

A small Python child process plays the console: it starts armsim through ``console.link.virtual.start_sim``
exactly as the engine does, prints armsim's pid, and is then SIGKILLed, so nothing of its own clean-up runs.
armsim must notice (its stdin control pipe closes with the child's last file descriptor) and exit, removing
its link symlink; an orphan reparented to PID 1 is the bug this guards against.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import serial

from tests.helpers import REPO, wait_until

GONE_TIMEOUT_S = 10.0  # generous: the machine is shared; armsim normally exits within one 20 ms frame

CHILD = textwrap.dedent(
    """
    import asyncio, sys, time
    from console.link.virtual import start_sim

    link = sys.argv[1] if len(sys.argv) > 1 else None
    # As the engine does: from a worker thread that ends before the process does.
    sim = asyncio.run(asyncio.to_thread(start_sim, link))
    print(sim.pid, sim.path, flush=True)
    time.sleep(300)
    """
)


def _alive(pid: int) -> bool:
    """True while pid runs; a zombie (exited, not yet reaped by its new parent) counts as gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start_console(armsim_binary: Path, *args: str) -> tuple[subprocess.Popen, int, str]:
    env = dict(os.environ, ARMCONSOLE_ARMSIM=str(armsim_binary))
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, *args], stdout=subprocess.PIPE, env=env, cwd=REPO, text=True
    )
    assert child.stdout is not None
    line = child.stdout.readline().split()
    assert len(line) == 2, "the child console did not start the simulated arm"
    return child, int(line[0]), line[1]


def _answers_status(path: str) -> bool:
    """armsim is not only alive but working: a STATUS_REQ gets its STATUS."""
    from console.link import protocol

    with serial.Serial(path, 115200, timeout=2) as port:
        port.write(protocol.encode(protocol.StatusRequest(), 7))
        decoder = protocol.FrameDecoder()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            for frame in decoder.feed(port.read(64)):
                if frame.seq == 7 and isinstance(frame.message, protocol.Status):
                    return True
    return False


def test_sigkilled_console_leaves_no_simulated_arm(armsim_binary: Path, tmp_path: Path):
    link = tmp_path / "ttyARM"
    child, pid, path = _start_console(armsim_binary, str(link))
    try:
        assert path == str(link) and link.is_symlink()
        # The worker thread that started it has ended; the arm must still be there and working.
        assert _alive(pid) and _answers_status(path)
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        wait_until(lambda: not _alive(pid), GONE_TIMEOUT_S, f"armsim {pid} to die with its SIGKILLed console",
                   interval=0.02)
        assert not link.is_symlink(), "armsim exited without removing its link"
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_armsim_exits_when_its_control_pipe_closes(armsim_binary: Path):
    # The mechanism itself, without Python in between: the writer closes, armsim ends cleanly (status 0).
    arm = subprocess.Popen(
        [str(armsim_binary), "--control-fd", "0"], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    try:
        assert arm.stdout is not None and arm.stdout.readline().startswith(b"/dev/")
        assert arm.poll() is None
        assert arm.stdin is not None
        arm.stdin.close()
        assert arm.wait(GONE_TIMEOUT_S) == 0
    finally:
        if arm.poll() is None:
            arm.kill()
            arm.wait()
        if arm.stdout is not None:
            arm.stdout.close()
