"""Spoken replies ("moving to pose two", "I can't reach that"), through espeak-ng or a configured command.

Why this shape:
- ``say`` never blocks the caller: the engine runs the arm's frames on the same loop, so the synthesizer
  runs as a subprocess from one worker thread. There is room for one reply playing and one waiting; a newer
  reply replaces the waiting one (a stale "moving to pose one" is worse than none when the arm is already
  somewhere else). ``dropped`` counts what was replaced.
- The console must never hear itself: ``speaking`` (a ``threading.Event``) is set the moment a reply is
  queued and cleared ``tail_s`` after the last one finished (room echo, the recognizer's own latency), and
  ``on_change(bool)`` is called on every change, from the worker thread (the engine hops to its loop with
  ``loop.call_soon_threadsafe``) so it can pause listening.
- Over SSH the speaker is on the remote machine, not with the operator: ``enabled = "auto"`` (the default)
  is off when ``SSH_CONNECTION`` or ``SSH_TTY`` is set; "on" and "off" force it. A missing command turns it
  off with a reason, never an error: spoken replies are a courtesy, not a dependency.

Command: config [speech] command, e.g. ``espeak-ng -v en-us -s 170``. It is split like a shell line (no shell
runs); the text replaces a ``{text}`` argument, or is appended as the last argument.
"""

from __future__ import annotations

import logging
import os
import shlex
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

log = logging.getLogger(__name__)

DEFAULT_COMMAND = "espeak-ng"
#: Listening stays paused this long after a reply ends (echo, the recognizer's buffer).
DEFAULT_TAIL_S = 0.4
#: A reply longer than this is cut at a word boundary: replies are confirmations, not lectures.
MAX_REPLY_CHARS = 120
#: A synthesizer that hangs is killed after this long.
SAY_TIMEOUT_S = 30.0


def short(text: str, limit: int = MAX_REPLY_CHARS) -> str:
    """The reply as spoken: one line, at most ``limit`` characters, cut at a word."""
    clean = " ".join(str(text).split())
    if len(clean) <= limit:
        return clean
    cut = clean[:limit].rsplit(" ", 1)[0]
    return cut.rstrip(",;:") + "..."


def over_ssh(environ: Mapping[str, str] | None = None) -> bool:
    env = os.environ if environ is None else environ
    return bool(env.get("SSH_CONNECTION") or env.get("SSH_TTY"))


def _section(config: Any) -> Any:
    """Accept a whole Config (with .speech), its SpeechSection, or None."""
    if config is None:
        return None
    return getattr(config, "speech", config)


class Speaker:
    """Speaks short replies without blocking; see the module docstring for the rules."""

    def __init__(
        self,
        config: Any = None,
        *,
        enabled: str | bool | None = None,
        command: str | Sequence[str] | None = None,
        tail_s: float = DEFAULT_TAIL_S,
        on_change: Callable[[bool], None] | None = None,
        environ: Mapping[str, str] | None = None,
    ) -> None:
        section = _section(config)
        if enabled is None:
            enabled = getattr(section, "enabled", "auto")
        if command is None:
            command = getattr(section, "command", DEFAULT_COMMAND) or DEFAULT_COMMAND
        self.command: list[str] = shlex.split(command) if isinstance(command, str) else list(command)
        self.tail_s = tail_s
        self.on_change = on_change
        self.enabled, self.reason = self._decide(enabled, environ)
        self.speaking = threading.Event()
        self.spoken: list[str] = []  # replies actually handed to the synthesizer, in order
        self.dropped = 0
        self.failures = 0
        self._pending: str | None = None
        self._lock = threading.RLock()  # on_change runs under it and may call say()
        self._wake = threading.Condition(self._lock)
        self._current: subprocess.Popen[bytes] | None = None
        self._closed = False
        self._thread: threading.Thread | None = None

    def _decide(self, enabled: str | bool, environ: Mapping[str, str] | None) -> tuple[bool, str]:
        mode = ("on" if enabled else "off") if isinstance(enabled, bool) else str(enabled).lower()
        if mode == "off":
            return False, "spoken replies are off ([speech] enabled = \"off\")"
        if mode == "auto" and over_ssh(environ):
            return False, "spoken replies are off over SSH (set [speech] enabled = \"on\" to hear them there)"
        if mode not in ("on", "auto"):
            return False, f"[speech] enabled must be auto, on or off, not {enabled!r}"
        if not self.command or shutil.which(self.command[0]) is None:
            name = self.command[0] if self.command else "(empty)"
            return False, f"spoken replies are off: the command {name!r} was not found (install espeak-ng)"
        return True, ""

    @property
    def is_speaking(self) -> bool:
        """True from ``say`` until ``tail_s`` after the last reply finished."""
        return self.speaking.is_set()

    def say(self, text: str) -> bool:
        """Queue a reply; returns at once. False when disabled, closed, or the text is empty."""
        text = short(text)
        if not self.enabled or self._closed or not text:
            return False
        with self._lock:
            if self._pending is not None:
                self.dropped += 1
            self._pending = text
            self._set_speaking(True)
            if self._thread is None:
                self._thread = threading.Thread(target=self._work, name="speaker", daemon=True)
                self._thread.start()
            self._wake.notify()
        return True

    def interrupt(self) -> None:
        """Cut the reply being spoken and forget the waiting one (an e-stop needs the silence)."""
        with self._lock:
            if self._pending is not None:
                self.dropped += 1
            self._pending = None
            proc = self._current
        if proc is not None and proc.poll() is None:
            proc.kill()

    def wait_quiet(self, timeout: float = 10.0) -> bool:
        """Block until nothing is spoken or waiting (tests, the CLI); True if it went quiet in time."""
        deadline = time.monotonic() + timeout
        while self.speaking.is_set():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def close(self) -> None:
        """Stop speaking and end the worker thread."""
        with self._lock:
            self._closed = True
            self._pending = None
            self._wake.notify()
        self.interrupt()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._set_speaking(False)

    # ------------------------------------------------------------------------------------------ worker

    def _argv(self, text: str) -> list[str]:
        if any("{text}" in arg for arg in self.command):
            return [arg.replace("{text}", text) for arg in self.command]
        return [*self.command, text]

    def _work(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                text, self._pending = self._pending, None
            self._speak(text)
            with self._lock:
                # The tail: stay "speaking" a little longer unless another reply is already waiting.
                if self._pending is None and not self._closed:
                    self._wake.wait(self.tail_s)
                if self._pending is None:
                    self._set_speaking(False)

    def _speak(self, text: str) -> None:
        argv = self._argv(text)
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
        except OSError as err:
            self.failures += 1
            log.warning("spoken reply failed: %s: %s", argv[0], err)
            return
        with self._lock:
            self._current = proc
            self.spoken.append(text)
        try:
            proc.wait(timeout=SAY_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        finally:
            with self._lock:
                self._current = None
        if proc.returncode not in (0, -9):
            self.failures += 1

    def _set_speaking(self, value: bool) -> None:
        if value == self.speaking.is_set():
            return
        if value:
            self.speaking.set()
        else:
            self.speaking.clear()
        if self.on_change is not None:
            try:
                self.on_change(value)
            except Exception:  # noqa: BLE001 - a listener's bug must not kill the speaker
                log.exception("speaker on_change callback failed")
