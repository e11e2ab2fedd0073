"""One owner per arm: a lock file per serial port, naming the process that drives the arm.

Two consoles writing to one arm would interleave their frames and fight over every servo. pyserial's
``exclusive=True`` (an ``flock`` on the open port, ``ArmLink._open``) already refuses a second writer, but its
refusal cannot say *who* holds the port, and ``armconsole serve`` starts one console per browser tab, so a
second tab (or a terminal next to it) must be told plainly: "the arm on PORT is in use by process N (started
at T)". That is this lock: a small JSON file per port, held with ``flock`` for as long as its ``ArmLink``
lives (across reconnects), recording the owner's pid, start time and port.

- **Which file.** One per device, named after the port's real path (symlinks resolved), so the simulated arm's
  stable link and its pty, or ``/dev/serial/by-id/...`` and ``/dev/ttyUSB0``, share one lock. The files live
  in ``$ARMCONSOLE_LOCK_DIR``, else ``$XDG_RUNTIME_DIR/armconsole/locks``, else ``/tmp/armconsole-locks-UID``
  (``/dev`` is not writable, and a lock beside a symlink would miss a console that opened the pty itself).
  Network URLs (``socket://``, ``rfc2217://``, ``loop://``) have no file and take no lock.
- **Stale locks.** The kernel drops an ``flock`` when its holder dies, however it dies (SIGKILL included), so
  a lock file whose lock is free is stale by definition: the next console takes it over and rewrites it
  (``PortLock.previous`` keeps what it said, for the log). The pid in the file is never trusted to decide.
- **Races.** A file unlinked between our open and our ``flock`` would be a lock nobody else sees: after
  locking, the path must still name the inode we locked, else we try again.

A later watch-only second view fits here: the lock file is the rendezvous. The owner would write where it
publishes its state (a Unix socket path, in the reserved ``watch`` key, null today); a second console that
finds the arm in use would connect there and show the owner's ArmState read-only, never opening the port. The
first version refuses (``PortInUse``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from console.errors import UserError

LOCK_DIR_ENV = "ARMCONSOLE_LOCK_DIR"
_ATTEMPTS = 5  # re-tries when the lock file was replaced under us (see "Races")


@dataclass(frozen=True)
class LockOwner:
    """What a lock file says about the console holding the port."""

    pid: int
    started: str  # local time, ISO 8601, seconds
    port: str

    @classmethod
    def from_text(cls, text: str) -> LockOwner | None:
        try:
            data = json.loads(text)
            return cls(int(data["pid"]), str(data["started"]), str(data["port"]))
        except (ValueError, KeyError, TypeError):
            return None  # empty (a lock being written) or not ours: nothing to name


class PortInUse(UserError):
    """Another live console owns the arm on this port."""

    def __init__(self, port: str, owner: LockOwner | None, lock_file: Path) -> None:
        who = (f"process {owner.pid} (started at {owner.started})" if owner is not None
               else f"another process (see {lock_file})")
        super().__init__(f"the arm on {port} is in use by {who}: one console drives an arm at a time; "
                         "close that console (or its browser tab) first")
        self.port = port
        self.owner = owner


def lock_dir() -> Path:
    """Where the lock files live (created, private to the user, on first use)."""
    configured = os.environ.get(LOCK_DIR_ENV)
    if configured:
        return Path(configured)
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and os.path.isdir(runtime):
        return Path(runtime) / "armconsole" / "locks"
    return Path("/tmp") / f"armconsole-locks-{os.getuid()}"


def lock_path(url: str) -> Path | None:
    """The lock file of ``url``'s device, or None for a network URL (no device to own)."""
    if "://" in url:
        return None
    real = os.path.realpath(url)
    return lock_dir() / f"{real.strip('/').replace('/', '_')}.lock"


class PortLock:
    """A held lock on one port; ``release()`` (or process death) frees it."""

    def __init__(self, port: str, path: Path, fd: int, previous: LockOwner | None) -> None:
        self.port = port
        self.path = path
        self.previous = previous  # the stale owner taken over, if the file named one
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, port: str) -> PortLock | None:
        """Take the lock of ``port`` for this process; None when the port has no lock file (a URL).

        Raises ``PortInUse`` naming the owner when a live console holds it, ``UserError`` when the lock
        directory cannot be written.
        """
        path = lock_path(port)
        if path is None:
            return None
        try:
            path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as err:
            raise UserError(f"cannot create the port lock directory {path.parent}: {err.strerror or err}. "
                            f"Set {LOCK_DIR_ENV} to a writable directory.") from None
        for _ in range(_ATTEMPTS):
            fd = _open_locked(port, path)
            if fd is not None:
                previous = LockOwner.from_text(_read(fd))
                _write(fd, port)
                return cls(port, path, fd, previous)
        raise UserError(f"cannot take the port lock {path}: it keeps being replaced")

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Free the lock (idempotent). The file is emptied, not removed: removing it would race (see above)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing drops the flock

    def __enter__(self) -> PortLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _open_locked(port: str, path: Path) -> int | None:
    """The fd of ``path`` locked by us; None when the file was replaced meanwhile (try again)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise UserError(f"cannot open the port lock {path}: {err.strerror or err}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        owner = LockOwner.from_text(_read(fd)) if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN) else None
        os.close(fd)
        if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise PortInUse(port, owner, path) from None
        raise UserError(f"cannot lock {path}: {err.strerror or err}") from None
    try:
        same = os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        same = False
    if not same:
        os.close(fd)
        return None
    return fd


def _read(fd: int) -> str:
    with contextlib.suppress(OSError):
        return os.pread(fd, 4096, 0).decode("utf-8", "replace")
    return ""


def _write(fd: int, port: str) -> None:
    record = {
        "pid": os.getpid(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime()),
        "port": port,
        "device": os.path.realpath(port),
        "argv": sys.argv[:8],
        "watch": None,  # reserved: where a watch-only view could read this owner's state (module docstring)
    }
    data = (json.dumps(record) + "\n").encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, data, 0)
