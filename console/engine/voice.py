"""The engine's voice pipeline: audio sources -> the recognizer (its own process) -> the engine's loop.

Part of the engine (split out of engine.py to keep each file readable). The recognizer blocks for
milliseconds to seconds (loading a model, decoding at an utterance's end) while holding the GIL, so it runs
in a child process (``console.voice.recognizer_process``); two threads here talk to it: a writer that sends audio
and a reader that receives results. Neither ever stalls the loop that streams setpoints to the arm. What a
result means is the interpreter's business (``console.voice.interpreter``, shared with ``armconsole listen``):
the reader asks it for the stop word, the engine for the final's verdict.

Hand-over rules (DESIGN.md section 1):
* audio goes to the writer thread through a *bounded* ``queue.Queue``; a live microphone drops its oldest
  block when the recognizer falls behind (fresh audio is worth more) and the recognizer is told of the
  hole (console/voice/recognizers/audio_gaps.py: that utterance is refused), a file waits for room;
* results come back with ``loop.call_soon_threadsafe``; partial results are coalesced so that at most one
  partial hand-over is pending at any time;
* the stop word (the grammar's, the user's files included) is checked *in the reader thread*, on every result,
  partial or final, accepted or rejected, before any coalescing: stopping wrongly is the safe error, so a
  stop heard by any path acts; once per utterance, an emergency stop after a plain one still escalates.
"""

from __future__ import annotations

import asyncio
import contextlib
import queue
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from console.engine import Engine

__all__ = ["VoicePipeline"]

AUDIO_QUEUE_BLOCKS = 64  # ~2 s of 30 ms blocks
LEVEL_EVENT_PERIOD_S = 1 / 15  # the level meter needs no more than 15 updates a second
MIC_OPEN_TIMEOUT_S = 3.0  # a device that delivers nothing for this long is not a usable microphone


class _Flush:
    """Marker in the audio queue: close the open utterance, then set ``done`` (from the reader thread)."""

    _next = 0

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.done: asyncio.Future[None] = loop.create_future()
        _Flush._next += 1
        self.token = _Flush._next

    def finish(self) -> None:
        def resolve() -> None:
            if not self.done.done():
                self.done.set_result(None)

        with contextlib.suppress(RuntimeError):
            self.loop.call_soon_threadsafe(resolve)


_CLOSE = object()
_GAP = object()  # marker in the audio queue: audio went missing before the next block


class VoicePipeline:
    """Owns the recognizer thread and the audio feeding tasks of one Engine."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._loop: asyncio.AbstractEventLoop | None = None
        self._audio: queue.Queue[Any] = queue.Queue(maxsize=AUDIO_QUEUE_BLOCKS)
        self._process: Any = None  # recognizer_process.RecognizerProcess
        self._writer: threading.Thread | None = None
        self._reader: threading.Thread | None = None
        self._flushes: dict[int, _Flush] = {}
        self._mic: Any = None
        self._mic_task: asyncio.Task[None] | None = None
        self._playing = 0  # files being played: the microphone is muted meanwhile
        self._talking = False  # push-to-talk pressed
        self._muted = False  # the console is speaking a reply
        self._partial: str | None = None  # latest partial not yet handed over
        self._interpreter: Any = None  # interpreter.Interpreter: the stop words, per utterance (reader thread)
        self._last_level_t = 0.0
        self.dropped_blocks = 0
        self._hole = False  # a block was dropped: the writer sends a gap before the next one (_put_live)
        self.backend = ""
        self.dead = False  # the recognizer process ended: this pipeline is finished, a new one must start

    # ------------------------------------------------------------------ life cycle

    async def open(self) -> None:
        """Start the recognizer process (it loads the model: up to seconds) and the two pipe threads."""
        from console.voice.interpreter import Interpreter
        from console.voice.recognizer_process import RecognizerProcess

        self._loop = asyncio.get_running_loop()
        voice = self.engine.config.voice
        backend = voice.backend
        model_path = voice.model or None
        if self.engine.grammar is None:
            raise RuntimeError("the command grammar is not available")
        self._interpreter = Interpreter(self.engine.grammar)  # its stop-word stage; the engine judges finals
        files = [str(p) for p in voice.grammar_files]
        process = RecognizerProcess(backend, files, str(model_path) if model_path else None,
                                    profile=getattr(voice, "profile", "") or None)
        await asyncio.to_thread(process.start)
        asked = process.settings.get("profile") or ""
        self.engine.on_voice_profile("" if process.profile_problem else asked, process.profile_problem or "")
        self._process, self.backend = process, backend
        self._writer = threading.Thread(target=self._write_loop, name="recognizer-writer", daemon=True)
        self._reader = threading.Thread(target=self._read_loop, name="recognizer-reader", daemon=True)
        self._writer.start()
        self._reader.start()

    @property
    def microphone(self) -> Any:
        """The open ``MicrophoneSource``, or None (the voice panel's device; tests watch its callbacks)."""
        return self._mic

    @property
    def recognizer_pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    async def close(self) -> None:
        self.close_microphone()
        if self._writer is not None:
            await asyncio.to_thread(self._put_blocking, _CLOSE)
            await asyncio.to_thread(self._writer.join, 5.0)
            self._writer = None
        if self._process is not None:
            await asyncio.to_thread(self._process.close)
            self._process = None
        if self._reader is not None:
            await asyncio.to_thread(self._reader.join, 5.0)
            self._reader = None

    # ------------------------------------------------------------------ inputs

    async def open_microphone(self) -> None:
        """Open the configured microphone and start feeding it. Raises AudioUnavailable at once when there
        is no usable device (the first block is awaited here, not in the background, so the caller knows)."""
        if self._mic_task is not None and not self._mic_task.done():
            return
        from console.voice.audio import MicrophoneSource

        device = self.engine.config.voice.device
        mic = MicrophoneSource(device if device not in ("", "default", None) else None)
        blocks = mic.blocks().__aiter__()
        try:
            first = await asyncio.wait_for(blocks.__anext__(), MIC_OPEN_TIMEOUT_S)
        except BaseException:
            mic.close()
            raise
        self._mic = mic
        self._mic_task = asyncio.create_task(self._feed_microphone(blocks, first), name="engine-microphone")

    def close_microphone(self) -> None:
        if self._mic is not None:
            self._mic.close()
            self._mic = None
        if self._mic_task is not None:
            self._mic_task.cancel()
            self._mic_task = None

    def set_talking(self, active: bool) -> None:
        self._talking = active

    def set_muted(self, muted: bool) -> None:
        """While the console speaks its reply the microphone is not fed (it must not hear itself)."""
        self._muted = muted

    async def _feed_microphone(self, blocks: Any, first: Any) -> None:
        try:
            block = first
            while True:
                self._level(block.level_dbfs)
                if not (self._playing or self._muted or not self._wants_audio()):
                    self._tap(block.samples)
                    if block.gap:
                        self._put_live(_GAP)
                    self._put_live(block.samples)
                block = await blocks.__anext__()
        except StopAsyncIteration:
            return
        except asyncio.CancelledError:
            raise
        except Exception as err:  # noqa: BLE001 - AudioUnavailable and device failures: voice off, keys work
            self.engine.on_voice_error(f"microphone: {err}")

    def _wants_audio(self) -> bool:
        mode = self.engine.state.listening
        return mode == "on" or (mode == "push_to_talk" and self._talking)

    async def play_file(self, path: Path, realtime: bool = True) -> bool:
        """Decode one WAV file through the pipeline; returns when its last result has been handed over."""
        from console.voice.audio import WavSource

        try:
            source = WavSource(path, realtime=realtime)
        except Exception as err:  # noqa: BLE001 - UserError with the file's problem
            self.engine.on_voice_error(str(err))
            return False
        assert self._loop is not None
        self._playing += 1
        try:
            async for block in source:
                self._level(block.level_dbfs)
                self._tap(block.samples)
                await self._put_waiting(block.samples)
            flush = _Flush(self._loop)
            await self._put_waiting(flush)
            await flush.done
        except RuntimeError as err:  # the recognizer process died under us
            self.engine.on_voice_error(str(err))
            return False
        finally:
            self._playing -= 1
        return not self.dead

    def _tap(self, samples: Any) -> None:
        """The audio the recognizer is about to hear, for the session log's utterance WAVs ([session]
        record_audio; the recorder keeps nothing when that is off)."""
        session = self.engine.session
        if session is not None:
            session.audio(samples.tobytes())

    def _put_live(self, item: Any) -> None:
        """Drop the oldest block for a live one when the recognizer falls behind. The hole is where the
        writer thread is: it sends a gap before the next block it takes (``_hole``, set before the drop so
        that the gap is never late)."""
        while True:
            try:
                self._audio.put_nowait(item)
                return
            except queue.Full:
                self._hole = True
                with contextlib.suppress(queue.Empty):
                    self._audio.get_nowait()
                    self.dropped_blocks += 1

    async def _put_waiting(self, item: Any) -> None:
        while not self.dead:
            try:
                self._audio.put_nowait(item)
                return
            except queue.Full:
                await asyncio.sleep(0.005)
        raise RuntimeError("the recognizer process ended")

    def _put_blocking(self, item: Any) -> None:
        self._audio.put(item, timeout=5.0)

    def _level(self, dbfs: float) -> None:
        now = time.monotonic()
        if now - self._last_level_t >= LEVEL_EVENT_PERIOD_S:
            self._last_level_t = now
            self.engine.on_level(dbfs)

    # ------------------------------------------------------------------ the two pipe threads

    def _write_loop(self) -> None:
        """Audio and flush markers from the queue to the recognizer process."""
        process = self._process
        while True:
            item = self._audio.get()
            if item is _CLOSE:
                return
            try:
                if self._hole or item is _GAP:  # a block dropped before this one, or the device's own gap
                    self._hole = False
                    process.send_gap()
                if isinstance(item, _Flush):
                    self._flushes[item.token] = item
                    process.send_flush(item.token)
                elif item is not _GAP:
                    process.send_audio(item)
            except (OSError, ValueError):  # the recognizer process died
                if isinstance(item, _Flush):
                    item.finish()
                return

    def _read_loop(self) -> None:
        """Results from the recognizer process: stop words at once, then hand-over to the loop."""
        from console.voice.recognizer_process import Result

        process = self._process
        while True:
            try:
                message = process.receive()
            except (EOFError, OSError):
                self.dead = True
                self._call(self.engine.on_voice_died, self)
                for flush in self._flushes.values():
                    flush.finish()
                return
            kind = message[0]
            if kind == "results":
                for fields in message[1]:
                    self._hand_over(Result(*fields))
            elif kind == "flushed":
                flush = self._flushes.pop(message[1], None)
                if flush is not None:
                    flush.finish()
            elif kind == "error":
                self._call(self.engine.on_voice_error, str(message[1]))

    def _hand_over(self, result: Any) -> None:
        """Runs in the reader thread: stop words first, then coalesced partials, then finals."""
        word = self._interpreter.act_on_stop(result)
        if word is not None:
            self._call(self.engine.on_speech_stop, word, result.text, time.monotonic())
        if result.kind == "partial":
            pending = self._partial is not None
            self._partial = result.text
            if not pending:
                self._call(self._deliver_partial)
            return
        acted = self._interpreter.close_utterance()
        self._partial = None
        self._call(
            self.engine.on_final,
            result.text,
            float(result.confidence),
            acted,
            getattr(result, "rejected", None),
        )

    def _deliver_partial(self) -> None:  # on the loop
        text, self._partial = self._partial, None
        if text is not None:
            self.engine.on_partial(text)

    def _call(self, fn: Any, *args: Any) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(fn, *args)

