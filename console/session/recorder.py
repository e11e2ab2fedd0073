"""The session recorder: an engine listener that writes every event to the session log, never blocking.

Why a thread: the engine's loop streams setpoints to the arm; a disk that stalls (a full disk, a slow SD
card, NFS) must never stall it. The listener runs on the loop and only decides what to keep, which is cheap:
high-rate events are thinned (``THROTTLE_S``: 5 frames a second of the 50 written, as many levels and progress
updates; the last one before anything else happens is always kept) and handed to a bounded queue.
A writer thread encodes them (``console.session.format``: deltas), writes them in batches and writes the
utterance WAVs. When the queue is full the event is dropped and counted (the log's ``end`` line says how many).

A write that fails (ENOSPC, EFBIG past a file size limit, a vanished folder) or a log that outgrows
``[session] max_mb`` turns recording off with one ``error`` event; the arm, the link and every view go on.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import queue
import signal
import threading
import time
import wave
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from console.events import Event
from console.session import store
from console.session.format import Encoder

log = logging.getLogger(__name__)

__all__ = ["QUEUE_ITEMS", "THROTTLE_S", "SessionRecorder", "ignore_file_size_signal"]

THROTTLE_S = {"frame": 0.2, "progress": 0.2, "level": 0.2}
QUEUE_ITEMS = 4096  # about a minute of a busy session: more means the disk has stopped
BATCH_ITEMS = 256
AUDIO_RATE = 16000
MAX_UTTERANCE_S = 30.0  # the audio kept for one utterance (the oldest goes first)
_STOP = object()


def ignore_file_size_signal() -> None:
    """A file size limit (``ulimit -f``) must end the recording, not the console: without this SIGXFSZ kills
    the process (and its arm link) at the first write past the limit; ignored, the write fails with EFBIG.
    Only from the main thread, and only when nobody chose a handler."""
    sig = getattr(signal, "SIGXFSZ", None)
    if sig is None or threading.current_thread() is not threading.main_thread():
        return
    with contextlib.suppress(ValueError, OSError):
        if signal.getsignal(sig) == signal.SIG_DFL:
            signal.signal(sig, signal.SIG_IGN)


class _Wav:
    __slots__ = ("name", "pcm")

    def __init__(self, name: str, pcm: bytes) -> None:
        self.name, self.pcm = name, pcm


class SessionRecorder:
    """One session's log. ``open()`` (blocking: run it in a thread), subscribe the instance, ``close()``.

    ``report(message)`` is called on ``loop`` once when recording stops on an error.
    """

    def __init__(self, settings: Any, header: dict[str, Any], *, loop: asyncio.AbstractEventLoop,
                 report: Callable[[str], None], folder: Path | None = None) -> None:
        self.settings = settings
        self.header = header
        self.folder = folder or store.sessions_dir()
        self.path = store.new_log_path(self.folder, header["started_unix"], header["pid"])
        self._loop = loop
        self._report = report
        self._t0 = float(header["monotonic_t0"])
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=QUEUE_ITEMS)
        self._thread: threading.Thread | None = None
        self._file: Any = None
        self._written = 0
        self._limit = float(settings.max_mb) * 1024 * 1024
        self._last_t: dict[str, float] = {}
        self._pending: dict[str, Event] = {}
        self._audio: deque[bytes] = deque()
        self._audio_bytes = 0
        self._utterances = 0
        self.active = False
        self.failed: str | None = None
        self.dropped = 0
        self.events = 0

    @property
    def backlog(self) -> int:
        """Items waiting for the writer thread (a benchmark paces itself on it)."""
        return self._queue.qsize()

    # ------------------------------------------------------------------ life cycle

    def open(self) -> bool:
        """Rotate the old logs, create this one with its header and start the writer. False (reported) when
        the folder or the file cannot be made: the console runs on without a log."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            store.rotate(self.folder, int(self.settings.keep), float(self.settings.max_mb))
            self._file = open(self.path, "xb", buffering=0)  # noqa: SIM115 - owned by the writer thread
            encoder = Encoder(self._t0)
            self._write(encoder.encode("session", self._t0, self.header))
        except OSError as err:
            self._stop_on_error(f"session recording is off: cannot write {self.path}: {err.strerror or err}")
            return False
        self.active = True
        self._thread = threading.Thread(target=self._run, args=(encoder,), name="session-writer", daemon=True)
        self._thread.start()
        return True

    def close(self, timeout: float = 5.0) -> None:
        """Write what is queued and an ``end`` line, then close the file (blocking: run it in a thread)."""
        if self._thread is None:
            return
        if self.active:
            self._flush_pending()
            self.active = False
        self._put_always(_STOP)
        self._thread.join(timeout)
        self._thread = None

    # ------------------------------------------------------------------ on the loop

    def __call__(self, event: Event) -> None:
        """The engine listener: thin high-rate events, queue the rest (never blocks)."""
        if not self.active:
            return
        period = THROTTLE_S.get(event.type)
        if period is not None:
            if event.t - self._last_t.get(event.type, -math.inf) < period:
                self._pending[event.type] = event  # kept if nothing newer of its type comes in time
                return
            self._pending.pop(event.type, None)
            self._last_t[event.type] = event.t
        self._flush_pending()
        extra = None
        if event.type == "transcript" and event.data.get("kind") == "final" and self._audio:
            extra = {"audio": self._take_utterance()}
        self._put(event, extra)

    def audio(self, pcm: bytes) -> None:
        """Microphone audio on its way to the recognizer (16 kHz mono int16), kept until the next final."""
        if not self.active or not self.settings.record_audio:
            return
        self._audio.append(pcm)
        self._audio_bytes += len(pcm)
        while self._audio_bytes > MAX_UTTERANCE_S * AUDIO_RATE * 2 and len(self._audio) > 1:
            self._audio_bytes -= len(self._audio.popleft())

    def _take_utterance(self) -> str:
        self._utterances += 1
        name = f"{self.path.stem}-u{self._utterances:04d}.wav"
        pcm = b"".join(self._audio)
        self._audio.clear()
        self._audio_bytes = 0
        self._put_item(_Wav(name, pcm))
        return name

    def _flush_pending(self) -> None:
        for type_, pending in sorted(self._pending.items(), key=lambda item: item[1].t):
            self._last_t[type_] = pending.t
            self._put(pending, None)
        self._pending.clear()

    def _put(self, event: Event, extra: dict[str, Any] | None) -> None:
        self._put_item((event, extra))

    def _put_item(self, item: Any) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _put_always(self, item: Any) -> None:
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                with contextlib.suppress(queue.Empty):
                    self._queue.get_nowait()
                    self.dropped += 1

    # ------------------------------------------------------------------ the writer thread

    def _run(self, encoder: Encoder) -> None:
        while True:
            batch = [self._queue.get()]
            with contextlib.suppress(queue.Empty):
                while len(batch) < BATCH_ITEMS:
                    batch.append(self._queue.get_nowait())
            out = bytearray()
            for item in batch:
                if item is _STOP:
                    out += encoder.encode("end", time.monotonic(), {"events": self.events, "dropped": self.dropped})
                    self._write_safely(bytes(out))
                    self._close_file()
                    return
                if self._file is None:
                    continue  # recording stopped on an error: drain until told to stop
                if isinstance(item, _Wav):
                    self._write_safely(bytes(out))
                    out.clear()
                    self._write_wav(item)
                    continue
                event, extra = item
                self.events += 1
                out += encoder.encode(event.type, event.t, event.data, extra)
            self._write_safely(bytes(out))

    def _write_safely(self, data: bytes) -> None:
        if not data or self._file is None:
            return
        if self._written + len(data) > self._limit:
            self._stop_on_error(f"session recording stopped: {self.path.name} reached [session] max_mb "
                                f"({self.settings.max_mb:g} MB) (the arm is not affected)")
            return
        try:
            self._write(data)
        except OSError as err:
            self._stop_on_error(f"session recording stopped: writing {self.path.name} failed: "
                                f"{err.strerror or err} (the arm is not affected)")

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            count = self._file.write(view)
            if not count:
                raise OSError("nothing written")
            view = view[count:]
            self._written += count

    def _write_wav(self, item: _Wav) -> None:
        path = self.folder / item.name
        try:
            with wave.open(str(path), "wb") as out:
                out.setnchannels(1)
                out.setsampwidth(2)
                out.setframerate(AUDIO_RATE)
                out.writeframes(item.pcm)
            self._written += len(item.pcm)
        except OSError as err:
            with contextlib.suppress(OSError):
                path.unlink()
            self._stop_on_error(f"session recording stopped: writing {item.name} failed: {err.strerror or err} "
                                f"(the arm is not affected)")

    def _close_file(self) -> None:
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            self._file = None

    def _stop_on_error(self, message: str) -> None:
        """Any thread: recording off for good, the file closed, one report on the loop."""
        self.active = False
        if self.failed is not None:
            return
        self.failed = message
        self._close_file()
        log.warning("%s", message)
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self._report, message)



async def start_recorder(config: Any, *, port: str | None, sim: bool,
                         report: Callable[[str], None]) -> SessionRecorder | None:
    """The recorder of one engine run, its log open (None when ``[session] record`` is off or the log
    cannot be made, which ``report`` was told). Subscribe it to the engine's events before anything else."""
    if not config.session.record:
        return None
    ignore_file_size_signal()
    loop = asyncio.get_running_loop()
    head = store.header(config, started=time.time(), t0=time.monotonic(), pid=os.getpid(), port=port, sim=sim)
    recorder = SessionRecorder(config.session, head, loop=loop, report=report)
    opened = await asyncio.to_thread(recorder.open)
    return recorder if opened else None
