"""The simulated arm: the real firmware core built for the host (``firmware/build/armsim``) behind a pty.

``start_sim()`` spawns it, reads the pty path it prints on its first stdout line and hands back a ``SimArm``
to connect an ``ArmLink`` to (``sim.path``) and to stop. Nothing here imitates the firmware: the console talks
to the same C code that runs on the PIC, at the same frame rate, optionally paced at a real baud rate.

The simulated arm dies with the process that started it, however that process ends (SIGKILL included):
armsim's stdin is a pipe whose only writer is this process (``--control-fd 0``), and armsim exits when the
kernel closes that pipe. A pipe rather than ``PR_SET_PDEATHSIG``, whose signal follows the *thread* that
forked: the engine starts the arm from a worker thread (``asyncio.to_thread``).
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

from console.errors import UserError

REPO = Path(__file__).resolve().parents[2]
ENV_VAR = "ARMCONSOLE_ARMSIM"  # an armsim binary elsewhere (an installed copy, a debug build)
START_TIMEOUT_S = 5.0


def armsim_path() -> Path:
    """Where the simulated arm binary is: ``$ARMCONSOLE_ARMSIM``, else the repository's firmware build."""
    override = os.environ.get(ENV_VAR)
    return Path(override) if override else REPO / "firmware" / "build" / "armsim"


class SimArm:
    """A running ``armsim``. ``path`` is its pty (or ``link_path`` when given); ``stop()`` ends it.

    With ``debug=True`` the firmware prints ``frame=<n> pulses=a,...,f`` on stderr whenever an output
    changes; those lines are collected (the last ``DEBUG_LINES``) so tests can check the pulses the firmware
    really generated, independently of what STATUS reports.
    """

    DEBUG_LINES = 5000

    def __init__(self, process: subprocess.Popen, pty_path: str, link_path: str | None) -> None:
        self.process = process
        self.pty_path = pty_path
        self.link_path = link_path
        self.debug_lines: deque[str] = deque(maxlen=self.DEBUG_LINES)
        self._stderr_thread: threading.Thread | None = None
        if process.stderr is not None:
            self._stderr_thread = threading.Thread(target=self._collect_stderr, daemon=True)
            self._stderr_thread.start()

    @property
    def path(self) -> str:
        """What to open: the stable symlink when there is one, else the pty itself."""
        return self.link_path or self.pty_path

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def last_pulses(self) -> list[int] | None:
        """The outputs of the latest debug line (needs ``debug=True``)."""
        for line in reversed(self.debug_lines):
            if "pulses=" in line:
                return [int(v) for v in line.split("pulses=", 1)[1].split(",")]
        return None

    def stop(self, timeout: float = 3.0) -> int:
        """Terminate (SIGTERM, then SIGKILL) and return the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        self._close_pipes()
        if self._stderr_thread is not None:
            self._stderr_thread.join(1.0)
        return self.process.returncode

    def kill(self) -> None:
        """Die abruptly, as an unplugged USB adapter would: no clean-up of the link symlink."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(3.0)

    def _close_pipes(self) -> None:
        for pipe in (self.process.stdin, self.process.stdout):
            if pipe is not None:
                pipe.close()

    def __enter__(self) -> SimArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _collect_stderr(self) -> None:
        assert self.process.stderr is not None
        for raw in self.process.stderr:
            self.debug_lines.append(raw.decode("utf-8", "replace").rstrip())


def start_sim(
    link_path: str | os.PathLike | None = None,
    baud: int | None = None,
    debug: bool = False,
    capture_debug: bool = True,
    extra_args: Sequence[str] = (),
) -> SimArm:
    """Start ``armsim`` and wait for its pty path. Raises UserError when it is not built or fails to start.

    ``link_path`` makes a stable symlink to the pty (restart with the same path and clients reconnect);
    ``baud`` paces the simulated wire at baud/10 bytes/s (armsim's default is 115200; 0 = unpaced).
    ``debug`` makes armsim print its pulse lines; they are collected in ``SimArm.debug_lines`` unless
    ``capture_debug`` is False, in which case they go to our own stderr. ``extra_args`` are passed to armsim
    as they are: ``--eeprom FILE``, ``--miscalibrate SEED``, ``--servos FILE``, ``--angles PATH``,
    ``--ssc32-only`` (firmware/README.md, "The simulated arm").
    """
    binary = armsim_path()
    if not binary.exists():
        raise UserError(
            f"the simulated arm is not built ({binary}). Build it with `make -C firmware virtual` "
            f"(or set {ENV_VAR} to an armsim binary)."
        )
    argv = [str(binary), "--control-fd", "0"]  # exits when our end of its stdin closes, even if we are killed
    if link_path is not None:
        argv += ["--link", os.fspath(link_path)]
    if baud is not None:
        argv += ["--baud", str(int(baud))]
    if debug:
        argv.append("--debug")
    argv += [str(arg) for arg in extra_args]
    process = subprocess.Popen(
        argv,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE if debug and capture_debug else None,
    )
    assert process.stdout is not None
    ready, _, _ = select.select([process.stdout], [], [], START_TIMEOUT_S)
    line = process.stdout.readline().decode("utf-8", "replace").strip() if ready else ""
    if not line:
        process.kill()
        process.wait()
        raise UserError(f"the simulated arm ({binary}) did not start: no pty path within {START_TIMEOUT_S:.0f} s")
    if link_path is not None:
        _wait_for(Path(link_path))
    return SimArm(process, line, os.fspath(link_path) if link_path is not None else None)


def _wait_for(path: Path, timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
