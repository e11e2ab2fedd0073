"""Headless mode: the same engine as the TUI, printing its events as JSON lines.

One event per line, ``{"type": ..., "t": ..., **fields}``, flushed at once so that a pipe (``| jq``), a test
or a benchmark sees events as they happen. A run does one of three things:

* ``--script FILE``: one command per line, as it would be spoken ("open the gripper"); blank lines and lines
  starting with ``#`` are skipped. Each line runs after the previous one's motion finished. The run stops at
  the first line that is refused or fails (later lines were written assuming the earlier ones happened),
  unless ``--keep-going``. Exit status 0 only when every line executed. Nobody is there to answer a
  confirmation: a line ``yes`` (or ``cancel``) right after the one that asks answers it; otherwise the
  asking line fails at once with the question in its reason, unless ``--yes`` answers every question yes
  (each ``confirmed`` event then says ``"by": "--yes"``).
* ``--wav FILE ...``: each file through the real recognizer into the same pipeline as a microphone. A file
  succeeds when it produced at least one command and nothing was refused while it played.
* neither: run until SIGINT/SIGTERM/SIGHUP (listening to the microphone with ``--listen on``).

After each line/file a ``done`` event {text, ok} is printed, and at the end a ``summary`` event
{executed, failed, exit}. SIGTERM and SIGHUP (the terminal went away) stop the run and leave the arm safe:
the engine halts, holds, and limps if the config says so.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from console.engine import Engine
from console.engine.dispatch import ConfirmPolicy
from console.errors import UserError
from console.events import Event
from console.voice.audio import check_wav

EXIT_OK = 0
EXIT_FAILED = 1  # a line or file was refused or failed
EXIT_NO_ARM = 2  # the link never came up
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}


class JsonPrinter:
    """An engine listener that writes each event as one JSON line. ``skip`` names types not to print."""

    def __init__(self, out: TextIO | None = None, skip: frozenset[str] = frozenset()) -> None:
        self.out = out or sys.stdout
        self.skip = skip

    def __call__(self, event: Event) -> None:
        if event.type in self.skip:
            return
        try:
            self.out.write(json.dumps(event.to_json(), default=_json_default) + "\n")
            self.out.flush()
        except (BrokenPipeError, ValueError):
            pass  # the reader went away (| head); the run goes on and ends normally


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "to_json"):
        return value.to_json()
    return str(value)


def read_script(path: Path) -> list[str]:
    """The commands of a script file: stripped, without blank lines and ``#`` comments."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such script file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: cannot read the script: {err}") from None
    return [line.strip() for line in text.splitlines() if line.strip() and not line.strip().startswith("#")]


@dataclass
class Tally:
    """What happened during one headless run."""

    executed: int = 0
    failed: int = 0
    failures: list[str] = field(default_factory=list)

    def record(self, text: str, ok: bool) -> None:
        if ok:
            self.executed += 1
        else:
            self.failed += 1
            self.failures.append(text)


class _Watcher:
    """Counts refusals and commands while one WAV file plays (a file has no per-line future)."""

    def __init__(self) -> None:
        self.rejected = 0
        self.errors = 0
        self.intents = 0

    def __call__(self, event: Event) -> None:
        if event.type == "rejected":
            self.rejected += 1
        elif event.type == "error":
            self.errors += 1
        elif event.type == "intent" and event.data.get("source") == "voice":
            self.intents += 1


async def run_headless(
    config: Any,
    *,
    port: str | None = None,
    sim: bool | None = None,
    sim_port: str | None = None,
    wav_files: tuple[Path, ...] = (),
    script: Path | None = None,
    listen: str = "off",
    keep_going: bool = False,
    yes: bool = False,
    out: TextIO | None = None,
    skip_types: frozenset[str] = frozenset(),
    on_engine: Callable[[Engine], None] | None = None,
    engine_options: dict[str, Any] | None = None,
) -> int:
    """Run one headless session; returns the exit status."""
    lines = read_script(script) if script is not None else []
    for wav in wav_files:
        check_wav(wav)  # a bad file is one line before anything starts (WavError, a UserError)
    engine = Engine(
        config, port=port, sim=sim, sim_port=sim_port, wav_files=wav_files, script=script, listen=listen,
        interactive=False,
        **(engine_options or {}),
    )
    engine.subscribe(JsonPrinter(out, skip_types))
    if on_engine is not None:
        on_engine(engine)
    loop = asyncio.get_running_loop()
    work: asyncio.Task[int] | None = None
    caught: list[int] = []

    def on_signal(signum: int) -> None:
        caught.append(signum)
        if work is not None:
            work.cancel()

    for signum in SIGNAL_EXIT:
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signum, on_signal, signum)
    tally = Tally()
    status = EXIT_OK
    try:
        await engine.start()
        if caught:
            pass  # a signal during start-up: go straight to a safe stop
        elif not engine.state.link.up:
            engine.emit("error", message="no arm: the link did not come up; nothing was executed")
            status = EXIT_NO_ARM
        else:
            run = _Run(engine, keep_going, yes, tally)
            work = asyncio.create_task(run.work(lines, wav_files, bool(script or wav_files)))
            status = await work
    except asyncio.CancelledError:
        status = SIGNAL_EXIT.get(caught[0], 130) if caught else 130
    finally:
        for signum in SIGNAL_EXIT:
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.remove_signal_handler(signum)
        await engine.shutdown()
    if caught and status == EXIT_OK:
        status = SIGNAL_EXIT.get(caught[0], 130)
    engine.emit("summary", executed=tally.executed, failed=tally.failed, failures=tally.failures, exit=status)
    return status


class _Run:
    """The lines and files of one run, and who answers the questions they raise (see ConfirmPolicy)."""

    def __init__(self, engine: Engine, keep_going: bool, yes: bool, tally: Tally) -> None:
        self.engine = engine
        self.keep_going = keep_going
        self.yes = yes
        self.tally = tally

    async def work(self, lines: list[str], wav_files: tuple[Path, ...], finite: bool) -> int:
        # A script has nobody to ask: a question fails its line at once unless the next line answers it.
        self.engine.confirm_policy = ConfirmPolicy.YES if self.yes else ConfirmPolicy.REFUSE
        if not await self._lines(lines):
            return EXIT_FAILED
        # A recording can answer for itself ("place ... yes"): the engine asks and waits, as at a desk.
        self.engine.confirm_policy = ConfirmPolicy.YES if self.yes else ConfirmPolicy.ASK
        for wav in wav_files:
            if not await self._wav(wav) and not self.keep_going:
                return EXIT_FAILED
        if not finite:
            await asyncio.Event().wait()  # until a signal cancels us
        return EXIT_OK if self.tally.failed == 0 else EXIT_FAILED

    async def _lines(self, lines: list[str]) -> bool:
        """Run the lines in order; False when the run stops at a failed one."""
        index = 0
        while index < len(lines):
            line = lines[index]
            answer = self.engine.answer_in(lines[index + 1]) if index + 1 < len(lines) else None
            answered = _Answerer(self.engine, answer)
            unsubscribe = self.engine.subscribe(answered)  # while the line runs, its question is answered
            try:
                ok = await self.engine.execute(line, "script")
            finally:
                unsubscribe()
            self._done(line, ok)
            if answered.used:
                index += 1
                self._done(lines[index], True)  # the yes/cancel line did its job
            if not ok and not self.keep_going:
                return False
            index += 1
            await asyncio.sleep(0)  # a refused line completes at once: let the loop breathe between lines
        return True

    async def _wav(self, wav: Path) -> bool:
        watcher = _Watcher()
        unsubscribe = self.engine.subscribe(watcher)
        try:
            played = await self.engine.play_wav(wav, realtime=False)
        finally:
            unsubscribe()
        ok = played and watcher.intents > 0 and watcher.rejected == 0 and watcher.errors == 0
        self.tally.record(str(wav), ok)
        self.engine.emit("done", text=str(wav), ok=ok, intents=watcher.intents, rejected=watcher.rejected)
        return ok

    def _done(self, text: str, ok: bool) -> None:
        self.tally.record(text, ok)
        self.engine.emit("done", text=text, ok=ok)


class _Answerer:
    """Answers the first question asked while one script line runs with the next line's yes (or cancel)."""

    def __init__(self, engine: Engine, answer: bool | None) -> None:
        self.engine = engine
        self.answer = answer
        self.used = False

    def __call__(self, event: Event) -> None:
        if event.type != "confirm" or self.answer is None or self.used:
            return
        self.used = True
        (self.engine.confirm if self.answer else self.engine.cancel)("script")
