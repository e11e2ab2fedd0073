"""Small helpers shared by the test modules.

``require_tool`` is the project's rule for external tools: a test that needs a
tool may skip only outside CI; in CI (``CI`` set) a missing tool is a failure,
so a broken install step can never turn into a green run.

``wait_until`` / ``wait_until_async`` are the project's rule for time: a test
waits for the event or condition it expects, polling it with a generous
timeout that fails the test, never for a fixed time before asserting. On a
quiet machine they return as soon as the condition holds; on a loaded one
they wait longer instead of failing.
"""

from __future__ import annotations

import asyncio
import inspect
import os
import shutil
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import TypeVar

import pytest

T = TypeVar("T")
Message = str | Callable[[], str]

REPO = Path(__file__).resolve().parents[1]


def in_ci() -> bool:
    return bool(os.environ.get("CI"))


def missing(what: str) -> None:
    """Skip outside CI, fail inside it."""
    if in_ci():
        pytest.fail(f"{what} is required in CI but is missing")
    pytest.skip(f"{what} is not available here")


def require_tool(name: str) -> str:
    """Return the path of an executable on PATH, or skip/fail as the rule says."""
    path = shutil.which(name)
    if path is None:
        missing(f"the tool {name!r}")
    return path  # type: ignore[return-value]


def require_file(path: Path, what: str) -> Path:
    if not path.exists():
        missing(f"{what} ({path})")
    return path


def _timed_out(timeout: float, message: Message) -> None:
    what = message() if callable(message) else message
    pytest.fail(f"timed out after {timeout:g} s waiting until {what}")


def wait_until(predicate: Callable[[], T], timeout: float = 10.0, message: Message = "the condition held",
               interval: float = 0.01) -> T:
    """Poll ``predicate`` until it returns something truthy, and return that; fail the test after
    ``timeout`` seconds with ``message`` (a string, or a function giving one with the state at that time)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            _timed_out(timeout, message)
        time.sleep(interval)


async def wait_until_async(predicate: Callable[[], T | Awaitable[T]], timeout: float = 10.0,
                           message: Message = "the condition held", interval: float = 0.01,
                           pause: Callable[[float], Awaitable[object]] = asyncio.sleep) -> T:
    """``wait_until`` on the event loop: the loop keeps running between polls (``pause``, e.g. a Textual
    pilot's); ``predicate`` may be a coroutine function (e.g. one that asks the board for its status)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if inspect.isawaitable(value):
            value = await value
        if value:
            return value  # type: ignore[return-value]
        if time.monotonic() > deadline:
            _timed_out(timeout, message)
        await pause(interval)


#: Python source that hides sounddevice as on a machine without libportaudio2 (importing it raises OSError,
#: as sounddevice does when the PortAudio library is missing); a test runs it first in a child process.
WITHOUT_PORTAUDIO = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "sounddevice":
            raise OSError("PortAudio library not found")
sys.meta_path.insert(0, Block())
"""


def as_nobody(job: Callable[[], str]) -> str:
    """``job()``'s text, run in a forked child that gave up root first (uid/gid 65534, "nobody").

    CI runs as root, and root may do what an operator may not (open any port, run real-time): to see what an
    ordinary user sees, the child drops its privileges exactly as a login outside those groups has none. Any
    exception becomes the returned text, so the parent's assertion shows it.
    """
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no pytest machinery from here on, only os._exit
        try:
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            text = job()
        except BaseException as err:  # noqa: BLE001 - reported to the parent as the test's failure
            text = f"unexpected {type(err).__name__}: {err}"
        os.write(write_end, text.encode())
        os._exit(0)
    os.close(write_end)
    os.waitpid(pid, 0)
    with os.fdopen(read_end, "rb") as pipe:
        return pipe.read().decode()
