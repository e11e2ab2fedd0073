"""Is the serial port there, may we open it, and is nobody else holding it?

Three different answers need three different fixes, which is why this is more than ``open()``: a missing
device is a cable or driver problem, a refused one a group problem (``dialout`` on Debian, and a new group
only applies from the next login), a busy one another program (a serial terminal, ModemManager, a second
console). A console holds its port's lock file (console/link/port_lock.py), which names it (pid, start time);
the console also opens the port exclusively, so the same open here finds one without a lock file; a program that holds the port without a lock (``cat``, ``screen``) is found by looking
through ``/proc/*/fd`` for the device, which also names the process for the fix line.
"""

from __future__ import annotations

import errno
import grp
import os
import pwd
from pathlib import Path

import serial

from console.doctor.findings import Finding, failed, info, passed
from console.errors import UserError
from console.link.port_lock import LOCK_DIR_ENV, PortInUse, PortLock

CHECK = "serial port"
PROC = Path("/proc")
SCAN_LIMIT = 20000  # fds looked at, at most: a busy machine's /proc must not make the doctor slow


def is_url(port: str) -> bool:
    """A pyserial URL (``socket://``, ``rfc2217://``, ``loop://``): no device file to look at."""
    return "://" in port


def holders(device: str, proc: Path = PROC) -> list[tuple[int, str]]:
    """(pid, command name) of every other process with ``device`` open, as far as we may look."""
    try:
        target = os.path.realpath(device)
    except OSError:
        return []
    found: list[tuple[int, str]] = []
    seen = 0
    for entry in proc.iterdir() if proc.is_dir() else ():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            fds = list((entry / "fd").iterdir())
        except OSError:  # another user's process, or gone
            continue
        for fd in fds:
            seen += 1
            try:
                if os.readlink(fd) == target:
                    found.append((int(entry.name), _command(entry)))
                    break
            except OSError:
                continue
        if seen > SCAN_LIMIT:
            break
    return found


def _command(entry: Path) -> str:
    try:
        return (entry / "comm").read_text().strip() or "?"
    except OSError:
        return "?"


def describe(found: list[tuple[int, str]]) -> str:
    return ", ".join(f"pid {pid} ({name})" for pid, name in found)


def group_name(gid: int) -> str:
    try:
        return grp.getgrgid(gid).gr_name
    except KeyError:
        return str(gid)


def in_group(name: str) -> tuple[bool, bool]:
    """(this session has the group, the user is listed in it): the second without the first means the
    user was added but has not logged in again since."""
    try:
        group = grp.getgrnam(name)
    except KeyError:
        return False, False
    session = group.gr_gid in os.getgroups() or os.getgid() == group.gr_gid
    try:
        user = pwd.getpwuid(os.getuid()).pw_name
    except KeyError:
        return session, False
    return session, session or user in group.gr_mem


def permission_fix(device: str, gid: int) -> tuple[str, str]:
    """(detail, fix) for a device we may not open."""
    group = group_name(gid)
    if group not in ("dialout", "uucp", "tty"):
        return (f"permission denied on {device} (group {group})",
                f"ask for read/write access to {device} (it belongs to group {group}), or use --port with "
                "another port")
    session, listed = in_group(group)
    if listed and not session:
        return (f"permission denied on {device}: you are in the '{group}' group, but not in this login session",
                "log out and in again (a new group applies from the next login), or run `newgrp dialout`")
    return (f"permission denied on {device}: it belongs to the '{group}' group and you are not in it",
            f"sudo usermod -aG {group} $USER, then log out and in again")


def check_port(port: str, baud: int) -> Finding:
    """The port exists, we may open it, and no other process holds it (opened and closed again at once)."""
    if is_url(port):
        return info(CHECK, f"{port} is a pyserial URL: not a device file, so existence and locks are not checked")
    if not os.path.exists(port):
        dangling = " (a link pointing at nothing)" if os.path.islink(port) else ""
        return failed(CHECK, f"{port} does not exist{dangling}",
                      "plug in the arm's USB-serial adapter (see `dmesg` for its name), list the ports with "
                      "`armconsole ports`, and set [link] port in the config (or pass --port)")
    st = os.stat(port)
    if not os.access(port, os.R_OK | os.W_OK):
        return failed(CHECK, *permission_fix(port, st.st_gid))
    owner = _console_owner(port)
    if owner is not None:
        return owner
    others = holders(port)
    try:
        serial.Serial(port, baudrate=baud, timeout=0, exclusive=True).close()
    except (serial.SerialException, OSError, ValueError) as exc:
        return _open_failed(port, exc, others, st.st_gid)
    if others:
        return failed(CHECK, f"{port} is also open in {describe(others)}: it would take the board's replies",
                      "close that program (a serial terminal, ModemManager: `sudo systemctl stop ModemManager`), "
                      "then run the doctor again")
    return passed(CHECK, f"{port} exists, opens, and no other process holds it")


def _console_owner(port: str) -> Finding | None:
    """Another console's port lock (console/link/port_lock.py) names the console that drives the arm."""
    try:
        lock = PortLock.acquire(port)
    except PortInUse as err:
        return failed(CHECK, str(err), "close that console (or its browser tab), then run the doctor again")
    except UserError as err:  # the lock directory: the console itself would stop on it too
        return failed(CHECK, str(err), f"make the directory writable, or set {LOCK_DIR_ENV}")
    if lock is not None:
        lock.release()
    return None


def _open_failed(port: str, exc: BaseException, others: list[tuple[int, str]], gid: int) -> Finding:
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.EACCES or "Permission denied" in text:
        return failed(CHECK, *permission_fix(port, gid))
    if code in (errno.EBUSY, errno.EAGAIN) or "exclusively lock" in text or "busy" in text.lower():
        who = f" by {describe(others)}" if others else " by another program"
        return failed(CHECK, f"{port} is busy: held{who}",
                      "close that program (another armconsole, a serial terminal, ModemManager), then run the "
                      "doctor again")
    return failed(CHECK, f"cannot open {port}: {text}",
                  "check the cable and the adapter (`dmesg`), and `armconsole ports`")
