"""The recognizer in a child process, so that decoding never stalls the engine's loop.

The engine's voice pipeline (console.engine.voice) starts it; what it sends back goes through the same
interpreter as ``listen`` (console.voice.interpreter). Why a process and not a thread: pocketsphinx and vosk
decode in C without releasing Python's GIL. Measured here: loading the pocketsphinx recognizer held the
GIL for 0.44 s at a stretch (long enough to trip the firmware's 500 ms watchdog), and finishing an
utterance stalled the 50 Hz setpoint stream by up to 84 ms, so the arm stuttered whenever someone spoke
during a motion. In its own process the recognizer has its own GIL.

The child is ``python -m console.voice.recognizer_process CONFIG_JSON`` (a plain subprocess: multiprocessing's
"spawn" would re-run the parent's ``__main__``, and "fork" is unsafe in a process that runs threads).
Messages are length-prefixed pickles on its stdin and stdout:
  parent -> child: ("audio", bytes of int16 samples) | ("gap",) | ("flush", token) | ("close",)
  child -> parent: ("ready", backend, profile_problem or None) | ("error", message) | ("results", [(kind, text, confidence,
                   rejected, audio_time), ...]) | ("flushed", token)
The child rebuilds the grammar from the same files (a Grammar object is not sent across). Its stderr
(decoder logs) goes to /dev/null so it can never scribble over the TUI. When the parent dies, the child
reads end-of-file and exits.
"""

from __future__ import annotations

import json
import os
import pickle
import struct
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from console import priority

__all__ = ["RecognizerProcess", "RecognizerUnavailable", "Result", "main", "read_message", "serve", "write_message"]

START_TIMEOUT_S = 60.0  # a vosk model can take a while to load on a slow disk
_HEADER = struct.Struct("<I")


@dataclass(frozen=True)
class Result:
    """A recognizer result as it crossed the process boundary (the fields the interpreter and engine use)."""

    kind: str
    text: str
    confidence: float
    rejected: str | None
    audio_time: float


class RecognizerUnavailable(RuntimeError):
    """The child could not build the recognizer (no model, bad grammar); the message says why."""


def write_message(stream: IO[bytes], message: tuple[Any, ...]) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def read_message(stream: IO[bytes]) -> tuple[Any, ...]:
    """The next message; EOFError when the other side is gone."""
    header = stream.read(_HEADER.size)
    if len(header) < _HEADER.size:
        raise EOFError("the other side closed the pipe")
    (size,) = _HEADER.unpack(header)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError("the other side closed the pipe mid-message")
    return pickle.loads(data)


class RecognizerProcess:
    """Owns the child process. ``start`` blocks until the model is loaded (call it from a thread)."""

    def __init__(self, backend: str, grammar_files: list[str], model_path: str | None,
                 profile: str | None = None) -> None:
        self.backend = backend
        self.settings = {"backend": backend, "grammar_files": grammar_files, "model_path": model_path,
                         "profile": profile}
        self.profile_problem: str | None = None  # from the child: why the voice profile is not in use
        self._process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self._process = subprocess.Popen(
            [sys.executable, "-m", "console.voice.recognizer_process", json.dumps(self.settings)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        )
        deadline = threading.Timer(START_TIMEOUT_S, self._process.kill)  # a hung start must not hang us
        deadline.start()
        try:
            message = read_message(self._process.stdout)  # type: ignore[arg-type]
        except EOFError:
            self.close()
            raise RecognizerUnavailable(
                f"the {self.backend} recognizer process ended while starting (or took over {START_TIMEOUT_S:g} s)"
            ) from None
        finally:
            deadline.cancel()
        if message[0] == "error":
            self.close()
            raise RecognizerUnavailable(message[1])
        self.profile_problem = message[2] if len(message) > 2 else None

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def send_audio(self, samples: np.ndarray) -> None:
        self._send(("audio", np.asarray(samples, dtype=np.int16).tobytes()))

    def send_gap(self) -> None:
        """Audio went missing before the next samples (console.voice.recognizers.audio_gaps)."""
        self._send(("gap",))

    def send_flush(self, token: int) -> None:
        self._send(("flush", token))

    def receive(self) -> tuple[Any, ...]:
        """The next message from the child; raises EOFError when it is gone."""
        assert self._process is not None and self._process.stdout is not None
        return read_message(self._process.stdout)

    def _send(self, message: tuple[Any, ...]) -> None:
        assert self._process is not None and self._process.stdin is not None
        write_message(self._process.stdin, message)

    def close(self, timeout: float = 3.0) -> None:
        process = self._process
        if process is None:
            return
        try:
            self._send(("close",))
        except (OSError, ValueError):
            pass
        for stream in (process.stdin,):
            if stream is not None:
                try:
                    stream.close()
                except OSError:
                    pass
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout)


def serve(settings: dict[str, Any], inbox: IO[bytes], outbox: IO[bytes]) -> None:
    """The child's main loop: build the recognizer, then decode what arrives until told to close."""
    priority.raise_thread_priority(priority.DECODER_NICE)  # keep up with the microphone on a busy machine
    try:
        from console.voice import recognizers
        from console.voice.grammar import load_grammar
        from console.voice.recognizers.audio_gaps import GapGuard

        grammar = load_grammar([Path(p) for p in settings["grammar_files"]])
        recognizer = recognizers.create(settings["backend"], grammar, settings["model_path"],
                                        profile=settings.get("profile") or None)
    except BaseException as err:  # noqa: BLE001 - ModelUnavailable, a bad grammar file: tell the parent
        write_message(outbox, ("error", str(err)))
        return
    write_message(outbox, ("ready", settings["backend"], getattr(recognizer, "profile_problem", None)))
    guarded = GapGuard(recognizer)  # audio lost before the next samples: its utterance is refused
    while True:
        try:
            message = read_message(inbox)
        except EOFError:
            return  # the parent is gone
        kind = message[0]
        if kind == "close":
            return
        if kind == "gap":
            guarded.mark_gap()
            continue
        try:
            found = guarded.accept(np.frombuffer(message[1], dtype=np.int16)) if kind == "audio" else guarded.flush()
        except Exception as err:  # noqa: BLE001 - a decoder failure must reach the operator
            write_message(outbox, ("error", f"recognizer failed: {err}"))
            found = []
        if found:
            write_message(outbox, ("results", [
                (r.kind, r.text, float(r.confidence), getattr(r, "rejected", None), float(r.audio_time))
                for r in found
            ]))
        if kind == "flush":
            write_message(outbox, ("flushed", message[1]))


def main() -> None:
    # The protocol owns the real stdout; anything a library prints goes to stderr instead.
    outbox = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    serve(json.loads(sys.argv[1]), sys.stdin.buffer, outbox)


if __name__ == "__main__":
    main()
