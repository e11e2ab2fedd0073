"""Audio sources: microphone, WAV file and raw PCM on stdin, all as 16 kHz mono int16 blocks.

Every source is an async iterator of ``AudioBlock`` so that the recognizer task does not care where sound
comes from. The microphone is the delicate one: PortAudio calls us from its own thread with a hard deadline,
so the callback only copies the samples and hands them to the asyncio loop with ``call_soon_threadsafe``
into a *bounded* queue. When the consumer falls behind we drop the oldest block and count it: late audio is
worth less than fresh audio, and an unbounded queue would only hide the problem until memory runs out.

``sounddevice`` is imported inside ``MicrophoneSource`` so that file and stdin input work on a machine
without the PortAudio library.
"""

from __future__ import annotations

import asyncio
import atexit
import logging
import math
import sys
import threading
import time
import wave
import weakref
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from console.errors import UserError
from console.voice import wavfile

log = logging.getLogger(__name__)

RATE = 16000
"""The one sample rate every recognizer gets."""

DEFAULT_BLOCK_MS = 30
"""30 ms blocks: the frame length of pocketsphinx's endpointer, and short enough for a live level meter."""

SILENCE_DBFS = -120.0


class AudioUnavailable(UserError):
    """No usable audio input (no PortAudio, no device, device gone). The console goes on with voice off."""


@dataclass(frozen=True)
class AudioBlock:
    """One block of 16 kHz mono int16 samples; ``audio_time`` is the stream time (s) at the END of the block.

    ``gap``: audio is missing right before this block (a live device fell behind: PortAudio's input overflow,
    or a block dropped because the consumer was too slow). Whoever feeds a recognizer tells it
    (console.voice.recognizers.audio_gaps): an utterance with a hole in it is not acted on.
    """

    samples: np.ndarray
    audio_time: float
    level_dbfs: float
    gap: bool = False


def level_dbfs(samples: np.ndarray) -> float:
    """RMS level in dB relative to full scale, for the UI's input meter (silence is -120)."""
    if samples.size == 0:
        return SILENCE_DBFS
    rms = math.sqrt(float(np.mean(np.square(samples.astype(np.float64)))))
    if rms <= 0.0:
        return SILENCE_DBFS
    return max(SILENCE_DBFS, 20.0 * math.log10(rms / 32768.0))


def to_mono_int16(data: np.ndarray) -> np.ndarray:
    """Any sample type, mono (N,) or (N, channels), -> mono int16.

    Each sample is scaled to -1..1 by its own type first (8-bit unsigned, 16/24-in-32/32-bit signed, floats
    as they are), and only then are the channels averaged: averaging raw integers into floats and then
    reading them as -1..1 clipped every multichannel file to full scale."""
    data = np.asarray(data)
    if data.dtype.kind == "f":
        scaled = data.astype(np.float32)
    elif data.dtype == np.uint8:  # 8-bit WAV is unsigned
        scaled = (data.astype(np.float32) - 128.0) / 128.0
    elif data.dtype.kind in "iu":
        scaled = (data.astype(np.float64) / float(2 ** (8 * data.dtype.itemsize - 1))).astype(np.float32)
    else:
        raise TypeError(f"cannot convert {data.dtype} samples to audio")
    frames = scaled.reshape(scaled.shape[0], -1)
    return wavfile.to_int16(wavfile.mix_down(frames))


class Resampler:
    """Streaming sample-rate converter to 16 kHz: windowed-sinc low-pass, then linear interpolation.

    A stream needs continuity across blocks, so the filter keeps its tail and the interpolator its fractional
    position. The low-pass matters when going down (48 kHz devices are common): without it, energy above
    8 kHz folds back into the speech band and the recognizer hears hiss. numpy only, no scipy dependency.
    """

    TAPS = 63

    def __init__(self, rate_in: int, rate_out: int = RATE) -> None:
        self.rate_in = rate_in
        self.rate_out = rate_out
        self.step = rate_in / rate_out
        cutoff = 0.5 * min(1.0, rate_out / rate_in) * 0.9  # as a fraction of rate_in
        n = np.arange(self.TAPS) - (self.TAPS - 1) / 2
        taps = 2 * cutoff * np.sinc(2 * cutoff * n) * np.hamming(self.TAPS)
        self.taps = taps / taps.sum()
        self._history = np.zeros(self.TAPS - 1)
        self._pending = np.zeros(0)  # filtered samples not yet fully interpolated
        self._position = 0.0  # next output position, in input samples from the start of _pending

    def process(self, samples: np.ndarray) -> np.ndarray:
        if self.rate_in == self.rate_out:
            return samples.astype(np.int16)
        x = np.concatenate([self._history, samples.astype(np.float64)])
        self._history = x[-(self.TAPS - 1):]
        filtered = np.convolve(x, self.taps, mode="valid")
        buf = np.concatenate([self._pending, filtered])
        if buf.size < 2:
            self._pending = buf
            return np.zeros(0, dtype=np.int16)
        count = int(math.floor((buf.size - 1 - self._position) / self.step)) + 1
        count = max(count, 0)
        positions = self._position + self.step * np.arange(count)
        out = np.interp(positions, np.arange(buf.size), buf)
        next_position = self._position + self.step * count
        keep_from = int(math.floor(next_position))
        self._pending = buf[keep_from:]
        self._position = next_position - keep_from
        return np.clip(np.round(out), -32768, 32767).astype(np.int16)


def resample(samples: np.ndarray, rate_in: int, rate_out: int = RATE) -> np.ndarray:
    """Convert a whole int16 mono signal (a file) to ``rate_out``."""
    return Resampler(rate_in, rate_out).process(samples)


class AudioSource:
    """Base class: an async iterator of ``AudioBlock``; ``close()`` stops it and releases the device."""

    def __aiter__(self) -> AsyncIterator[AudioBlock]:
        return self.blocks()

    async def blocks(self) -> AsyncIterator[AudioBlock]:  # pragma: no cover - abstract
        raise NotImplementedError
        yield

    def close(self) -> None:
        """Release the input; safe to call twice."""

    async def __aenter__(self) -> AudioSource:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()


def _chunks(samples: np.ndarray, block: int, start_time: float = 0.0):
    """Yield (block, end_time) pairs of ``block`` samples; the last block may be shorter."""
    for start in range(0, samples.size, block):
        chunk = samples[start:start + block]
        yield chunk, start_time + (start + chunk.size) / RATE


def write_wav(path: str | Path, samples: np.ndarray, rate: int = RATE) -> Path:
    """Write mono samples as a 16-bit WAV, clipping to the int16 range (the counterpart of ``read_wav``)."""
    path = Path(path)
    with wave.open(str(path), "wb") as wav:
        wav.setnchannels(1)
        wav.setsampwidth(2)
        wav.setframerate(rate)
        wav.writeframes(np.clip(np.asarray(samples), -32768, 32767).astype(np.int16).tobytes())
    return path


def read_wav(path: str | Path) -> np.ndarray:
    """Load a WAV file of any rate, width, encoding and channel count as 16 kHz mono int16.

    Every problem with the file is a ``wavfile.WavError`` (a ``UserError``) naming the file and what is
    wrong, so ``listen``, ``run --wav`` and the TUI's demo clips all say the same one line."""
    rate, samples = wavfile.read_mono(path)
    return resample(samples, rate)


def check_wav(path: str | Path) -> wavfile.WavFormat:
    """The header of a WAV file, checked as ``read_wav`` would, without reading the samples (so that a run
    with a bad file refuses before it starts anything)."""
    return wavfile.probe(path)


class WavSource(AudioSource):
    """A WAV file, converted to 16 kHz mono; paced like a live input (``realtime``) or as fast as possible."""

    def __init__(self, path: str | Path, realtime: bool = False, block_ms: int = DEFAULT_BLOCK_MS) -> None:
        self.path = Path(path)
        self.realtime = realtime
        self.block = RATE * block_ms // 1000
        self.samples = read_wav(self.path)
        self._closed = False

    @property
    def duration(self) -> float:
        return self.samples.size / RATE

    async def blocks(self) -> AsyncIterator[AudioBlock]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        for chunk, end_time in _chunks(self.samples, self.block):
            if self._closed:
                return
            if self.realtime:
                delay = t0 + end_time - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
            else:
                await asyncio.sleep(0)  # let other tasks run between blocks
            yield AudioBlock(chunk, end_time, level_dbfs(chunk))

    def close(self) -> None:
        self._closed = True


class StdinSource(AudioSource):
    """Raw signed 16-bit little-endian mono PCM on stdin (``sox ... -t raw - | armconsole listen -``)."""

    def __init__(self, rate: int = RATE, stream: BinaryIO | None = None,
                 block_ms: int = DEFAULT_BLOCK_MS) -> None:
        self.stream = stream if stream is not None else sys.stdin.buffer
        self.resampler = Resampler(rate)
        self.read_bytes = 2 * (rate * block_ms // 1000)
        self._closed = False

    async def blocks(self) -> AsyncIterator[AudioBlock]:
        produced = 0
        leftover = b""
        while not self._closed:
            data = await asyncio.to_thread(self.stream.read, self.read_bytes)
            if not data:
                return
            data = leftover + data
            usable = len(data) - len(data) % 2
            leftover = data[usable:]
            samples = self.resampler.process(np.frombuffer(data[:usable], dtype="<i2"))
            if samples.size:
                produced += samples.size
                yield AudioBlock(samples, produced / RATE, level_dbfs(samples))

    def close(self) -> None:
        self._closed = True


def _close_stream(stream) -> None:
    try:
        stream.stop()
        stream.close()
    except Exception:  # noqa: BLE001 - the device may already be gone
        pass


class MicrophoneSource(AudioSource):
    """A sounddevice ``InputStream``: device by index or (part of its) name, resampled to 16 kHz.

    The stream opens at 16 kHz when the device accepts it, else at the device's default rate and we resample.
    ``dropped`` counts blocks thrown away because the consumer was too slow; ``status_flags`` counts PortAudio
    overflow reports; the block after either carries ``gap``. A device that stops delivering (unplugged) ends
    the iteration with ``AudioUnavailable``.

    The stream asks PortAudio for its high input latency (``LATENCY``): a bigger device buffer, not a later
    block (a block is delivered as soon as it is full), so that a capture thread the kernel runs late on a
    busy machine finds its audio still there instead of overflowing.
    """

    QUEUE_BLOCKS = 64  # about 2 s of 30 ms blocks
    STALL_S = 2.0  # no callback for this long: the device is gone
    CLOSE_WAIT_S = 0.5  # longest the caller waits for PortAudio to close a stream (a vanished device may hang it)
    FIRST_BLOCK_S = 6.0  # opening can be slow (PulseAudio, Bluetooth): more patience for the first block
    LATENCY = "high"  # PortAudio's suggested input latency (class docstring)

    def __init__(self, device: int | str | None = None, block_ms: int = DEFAULT_BLOCK_MS,
                 rate: int | None = None) -> None:
        if isinstance(device, str) and device.strip().isdigit():
            device = int(device)  # "3" from a config file means device index 3
        self.device = device if device not in ("", "default") else None
        self.block_ms = block_ms
        self.forced_rate = rate  # open the device at this rate (and resample) instead of asking for 16 kHz
        self.dropped = 0
        self.status_flags = 0
        self.rate: int | None = None
        self._stream = None
        self._queue: asyncio.Queue | None = None
        self._closed = False
        self._failure: str | None = None
        self._gap = False  # audio went missing since the last block handed out
        self._last_callback = 0.0  # monotonic time of PortAudio's latest callback (its own thread)
        self.callbacks = 0  # blocks PortAudio delivered, whether or not anybody read them yet

    @staticmethod
    def _sounddevice():
        try:
            import sounddevice
        except OSError as err:  # the PortAudio shared library is missing
            raise AudioUnavailable(
                f"no PortAudio library ({err}); install it (Debian: `apt install libportaudio2`) "
                "or use a WAV file / stdin; voice input stays off") from None
        return sounddevice

    def _open(self, loop: asyncio.AbstractEventLoop) -> None:
        sd = self._sounddevice()
        try:
            info = _query_input(sd, self.device)
        except (ValueError, sd.PortAudioError) as err:
            raise AudioUnavailable(
                f"no input device {self.device!r} ({err}); list them with "
                "`python -m sounddevice` and set [voice] device in the config; voice input stays off") from None
        device = info["index"] if isinstance(info, dict) and "index" in info else self.device
        rate = self.forced_rate or RATE
        try:
            sd.check_input_settings(device=device, channels=1, dtype="int16", samplerate=rate)
        except Exception:  # noqa: BLE001 - PortAudio reports unsupported rates in several ways
            rate = int(info["default_samplerate"])
        self.rate = rate
        self._resampler = Resampler(rate)
        self._queue = asyncio.Queue(maxsize=self.QUEUE_BLOCKS)
        self._produced = 0

        def deliver(block: np.ndarray, overflowed: bool) -> None:  # runs on the loop
            assert self._queue is not None
            if self._queue.full():
                self._queue.get_nowait()
                self.dropped += 1
                self._gap = True  # before the block now at the head of the queue, the next one handed out
            self._queue.put_nowait((block, overflowed))  # an overflow lost audio right before this block

        def callback(indata, frames, time_info, status) -> None:  # PortAudio thread: copy, hand over, return
            self._last_callback = time.monotonic()
            self.callbacks += 1
            if status:
                self.status_flags += 1
            try:
                loop.call_soon_threadsafe(deliver, indata[:, 0].copy(), bool(status.input_overflow))
            except RuntimeError:  # loop closed while the stream was still running
                pass

        def finished() -> None:
            if not self._closed:
                try:
                    loop.call_soon_threadsafe(self._fail, "the input device stopped delivering audio")
                except RuntimeError:
                    pass

        try:
            self._stream = sd.InputStream(
                device=device, channels=1, dtype="int16", samplerate=rate,
                blocksize=rate * self.block_ms // 1000, latency=self.LATENCY, callback=callback,
                finished_callback=finished)
            _LIVE_SOURCES.add(self)
            self._stream.start()
        except sd.PortAudioError as err:
            raise AudioUnavailable(f"cannot open input device {info.get('name', device)!r}: {err}; "
                                   "voice input stays off") from None
        self.device_name = info.get("name", str(device))

    def _fail(self, reason: str) -> None:
        self._failure = reason
        if self._queue is not None:
            try:
                self._queue.put_nowait(None)
            except asyncio.QueueFull:
                self._queue.get_nowait()
                self._queue.put_nowait(None)

    def discard_queued(self) -> int:
        """Drop the blocks waiting to be read (audio from before now: enrollment starts each take fresh);
        returns how many. A failure marker stays, so a device that went away is still reported."""
        dropped = 0
        queue = self._queue
        while queue is not None and not queue.empty():
            block = queue.get_nowait()
            if block is None:
                queue.put_nowait(None)
                break
            dropped += 1
        return dropped

    async def blocks(self) -> AsyncIterator[AudioBlock]:
        loop = asyncio.get_running_loop()
        if self._stream is None:
            self._open(loop)
        assert self._queue is not None
        patience = self.FIRST_BLOCK_S
        try:
            while not self._closed:
                try:
                    # asyncio.timeout, not wait_for: in Python 3.11 wait_for loses a cancellation that arrives
                    # as a block does (seen: Ctrl-C in `train NAME` went unheard and the flow recorded on)
                    async with asyncio.timeout(patience):
                        raw = await self._queue.get()
                except TimeoutError:
                    if self._delivering(patience):
                        continue  # the device delivers: this loop was late (frozen), the blocks are queued
                    raw = None
                    self._failure = self._failure or f"no audio from the input device for {patience:.0f} s"
                patience = self.STALL_S
                if raw is None:
                    if self._closed:
                        return
                    raise AudioUnavailable(f"{self._failure}; voice input is off, the keyboard still works")
                raw, overflowed = raw
                self._gap = self._gap or overflowed
                samples = self._resampler.process(raw)
                if samples.size == 0:
                    continue
                self._produced += samples.size
                gap, self._gap = self._gap, False
                yield AudioBlock(samples, self._produced / RATE, level_dbfs(samples), gap)
        finally:
            self.close()

    def _delivering(self, within: float) -> bool:
        """PortAudio called back within the last ``within`` seconds, or blocks wait in the queue."""
        queued = self._queue is not None and not self._queue.empty()
        return queued or time.monotonic() - self._last_callback < within

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._queue is not None:
            self._fail("closed")
        stream, self._stream = self._stream, None
        if stream is None:
            return
        # Stopping a stream whose sound server died can block inside PortAudio for good (seen with ALSA's pulse
        # plugin after PulseAudio was killed), and close() runs on the event loop: close in a thread, wait a
        # little, and leave a stuck one behind rather than freeze the console.
        closer = threading.Thread(target=_close_stream, args=(stream,), name="mic-close", daemon=True)
        closer.start()
        closer.join(self.CLOSE_WAIT_S)
        if closer.is_alive():
            log.warning("the input device did not close within %.1f s (it vanished?); left behind", self.CLOSE_WAIT_S)
            global _STUCK_STREAMS
            _STUCK_STREAMS += 1
            _skip_portaudio_terminate()


def _query_input(sd: Any, device: int | str | None) -> Any:
    """The input device's info, rescanning once if it is not there.

    PortAudio lists the devices once, when it is initialised: a microphone plugged in (or a sound server
    started) after that stays invisible to this process for good. Before saying "no input device", list them
    afresh. Re-initialising closes every open PortAudio stream, so it is done only when this process has none
    (sounddevice's init/terminate pair is private API, hence the guard)."""
    try:
        return sd.query_devices(device, kind="input")
    except (ValueError, sd.PortAudioError):
        terminate, initialize = getattr(sd, "_terminate", None), getattr(sd, "_initialize", None)
        if terminate is None or initialize is None or _streams_open():
            raise
        terminate()
        initialize()
        return sd.query_devices(device, kind="input")


def _streams_open() -> bool:
    """Whether this process holds a PortAudio stream: a microphone in use, or one left stuck in PortAudio
    (re-initialising would hang on that one as the exit handler would)."""
    return _STUCK_STREAMS > 0 or any(source._stream is not None for source in _LIVE_SOURCES)


#: Every MicrophoneSource whose stream is open (only this module opens PortAudio streams).
_LIVE_SOURCES: weakref.WeakSet[MicrophoneSource] = weakref.WeakSet()
_STUCK_STREAMS = 0


def _skip_portaudio_terminate() -> None:
    """A stream is stuck in PortAudio: its exit handler (Pa_Terminate) would hang on it, and the console would
    never exit. Skip it; the process's exit frees what PortAudio holds. (sounddevice's handler is private API,
    hence the guard.)"""
    sounddevice = sys.modules.get("sounddevice")
    handler = getattr(sounddevice, "_exit_handler", None)
    if handler is not None:
        atexit.unregister(handler)
