"""Leave the arm safe when the operator's terminal goes away.

Over SSH the terminal can vanish in two ways: a SIGHUP/SIGTERM reaches the console (the usual case), or it
does not (the console is not the session leader: ``tmux new 'make run'`` then the server dies, and make
swallows the hangup), and the only sign is that the terminal itself stops working. In both cases the arm is
stopped FIRST, before Textual tries to restore a screen that no longer exists (that teardown can block on a
dead terminal, and the engine's stop would then never run). A last-resort timer ends the process if the UI
still does not exit.

In a browser (``armconsole serve``) there is no terminal: textual-serve asks the console to quit when the tab
closes, and the normal exit path stops the arm. What is left is the server dying without asking (killed, or
crashed): then nothing would ever tell the console, which would go on owning the arm with nobody watching.
So a console started by the server also watches its parent (``parent_pid``): once it is gone (the console
was re-parented), that is a hangup too.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
import termios
import threading
from collections.abc import Awaitable, Callable

POLL_S = 0.5  # how often the terminal is checked
STOP_TIMEOUT_S = 3.0  # the engine's safe stop must finish within this
EXIT_GRACE_S = 2.0  # after the stop, the UI gets this long to exit before the process is ended


class HangupGuard:
    """Calls ``safe_stop`` once when the terminal goes away, then ``exit_ui``; ends the process if stuck."""

    def __init__(self, safe_stop: Callable[[], Awaitable[None]], exit_ui: Callable[[], None],
                 tty_fd: int | None = None, parent_pid: int | None = None) -> None:
        self._safe_stop = safe_stop
        self._exit_ui = exit_ui
        self._tty_fd = tty_fd if tty_fd is not None else _terminal_fd()
        self._parent_pid = parent_pid  # watched when given: its death is a hangup (a browser's server)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fired = False
        self._closed = threading.Event()
        self.reason = ""

    def install(self) -> None:
        self._loop = asyncio.get_running_loop()
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            for sig in (signal.SIGHUP, signal.SIGTERM):
                self._loop.add_signal_handler(sig, self.trigger, signal.Signals(sig).name)
        if self._tty_fd is not None:
            threading.Thread(target=self._watch_terminal, name="tty-watch", daemon=True).start()
        if self._parent_pid is not None:
            threading.Thread(target=self._watch_parent, name="parent-watch", daemon=True).start()

    def close(self) -> None:
        """The app is exiting normally: stop watching."""
        self._closed.set()

    def trigger(self, reason: str) -> None:
        """Loop thread only. Idempotent: the first hangup wins."""
        if self._fired:
            return
        self._fired = True
        self.reason = reason
        asyncio.ensure_future(self._stop_then_exit())

    async def _stop_then_exit(self) -> None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._safe_stop(), STOP_TIMEOUT_S)
        threading.Thread(target=self._end_if_stuck, name="hangup-exit", daemon=True).start()
        self._exit_ui()

    def _end_if_stuck(self) -> None:
        if not self._closed.wait(EXIT_GRACE_S):
            os._exit(128 + signal.SIGHUP)

    def _watch_terminal(self) -> None:
        while not self._closed.wait(POLL_S):
            try:
                termios.tcgetattr(self._tty_fd)
            except (termios.error, OSError):
                if self._loop is not None and not self._loop.is_closed():
                    self._loop.call_soon_threadsafe(self.trigger, "terminal gone")
                return


    def _watch_parent(self) -> None:
        while not self._closed.wait(POLL_S):
            if os.getppid() != self._parent_pid:
                if self._loop is not None and not self._loop.is_closed():
                    self._loop.call_soon_threadsafe(self.trigger, "server gone")
                return


def _terminal_fd() -> int | None:
    for stream in (sys.__stdin__, sys.__stdout__):
        with contextlib.suppress(AttributeError, ValueError, OSError):
            if stream is not None and os.isatty(stream.fileno()):
                return stream.fileno()
    return None
