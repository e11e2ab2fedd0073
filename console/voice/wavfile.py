"""WAV files as a user has them: a small RIFF reader for every PCM and float layout, and one clear line for
anything else.

Why not the standard library's ``wave``: it reads only format tag 1, so the WAVE_FORMAT_EXTENSIBLE files
that sox, Audacity and most recorders write for 24-bit, 32-bit or more than two channels, and every 32-bit
float file, were refused as "unknown format: 65534". Why not libsndfile (``soundfile``): it would be a new
native dependency for one job that fits in this module (docs/voice.md gives the comparison).

What is read: RIFF/WAVE with format PCM (1), IEEE float (3) or EXTENSIBLE (0xFFFE) carrying either; 8-bit
unsigned, 16, 24 and 32-bit signed integers, 32 and 64-bit floats; any channel count and rate; chunks in any
order (LIST, fact, cue, ... are skipped). A data size of 0xFFFFFFFF (a writer that streamed and never came
back) means "to the end of the file". Everything else raises ``WavError`` naming the file and what is
wrong: not a file, a directory, not RIFF/WAVE, a compressed encoding, rate 0, no channels, a header that
promises more audio than the file holds.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from console.errors import UserError

PCM, IEEE_FLOAT, EXTENSIBLE = 0x0001, 0x0003, 0xFFFE
#: The 14 bytes every standard EXTENSIBLE sub-format GUID ends with (KSDATAFORMAT_SUBTYPE_*).
GUID_TAIL = b"\x00\x00\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71"
STREAMED = 0xFFFFFFFF

#: Encodings seen in the wild that are not PCM: named in the message so the user knows what they have.
OTHER_ENCODINGS = {0x0002: "MS ADPCM", 0x0006: "A-law", 0x0007: "mu-law", 0x0011: "IMA ADPCM",
                   0x0031: "GSM 6.10", 0x0050: "MPEG", 0x0055: "MP3"}

MIN_RATE, MAX_RATE = 1000, 1_000_000
MAX_SECONDS = 3600.0  # a command clip is seconds long; an hour would already take gigabytes to convert
FRAMES_PER_BLOCK = 1 << 20  # decode in blocks: a long stereo float file never sits in memory as float64


class WavError(UserError):
    """A file that is not a readable WAV: the message names the file, what is wrong and how to convert it."""


@dataclass(frozen=True)
class WavFormat:
    """What the header says. ``bits`` is the container size of one sample (8, 16, 24, 32 or 64)."""

    encoding: str  # "pcm" or "float"
    channels: int
    rate: int
    bits: int
    frames: int
    data_offset: int

    @property
    def block_align(self) -> int:
        return self.channels * self.bits // 8

    @property
    def duration(self) -> float:
        return self.frames / self.rate

    def describe(self) -> str:
        kind = "float" if self.encoding == "float" else "bit"
        return f"{self.bits}-{kind}, {self.channels} channel(s), {self.rate} Hz, {self.duration:.2f} s"


def _fail(path: Path, problem: str, convert: bool = True) -> WavError:
    hint = f"; convert it with `sox {path.name} -r 16000 -c 1 -b 16 out.wav`" if convert else ""
    return WavError(f"{path}: {problem}{hint}")


def _open(path: Path) -> BinaryIO:
    try:
        return path.open("rb")
    except FileNotFoundError:
        raise WavError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise WavError(f"{path}: is a directory, not a WAV file") from None
    except OSError as err:
        raise WavError(f"{path}: cannot read the file: {err.strerror or err}") from None


def probe(path: str | Path) -> WavFormat:
    """Read and check the header (not the samples): raises ``WavError`` for anything ``read`` would refuse."""
    path = Path(path)
    with _open(path) as handle:
        return _scan(path, handle)


def _scan(path: Path, handle: BinaryIO) -> WavFormat:
    try:
        size = _file_size(handle)
        head = handle.read(12)
    except OSError as err:
        raise WavError(f"{path}: cannot read the file: {err.strerror or err}") from None
    if not head:
        raise _fail(path, "an empty file, not a WAV file", convert=False)
    if len(head) < 12 or head[:4] not in (b"RIFF", b"RF64") or head[8:12] != b"WAVE":
        raise _fail(path, "not a PCM WAV file (no RIFF/WAVE header)")
    if head[:4] == b"RF64":
        raise _fail(path, "an RF64 (over 4 GB) WAV file, which is not supported")
    fmt: tuple[str, int, int, int] | None = None
    position = 12
    while position + 8 <= size:
        handle.seek(position)
        chunk_id, chunk_size = struct.unpack("<4sI", handle.read(8))
        body = position + 8
        if chunk_id == b"fmt ":
            if chunk_size < 16 or body + chunk_size > size:
                raise _fail(path, "truncated: the format chunk is cut short", convert=False)
            fmt = _format(path, handle.read(chunk_size))
        elif chunk_id == b"data":
            if fmt is None:
                raise _fail(path, "the audio data comes before its format chunk")
            return _data(path, fmt, body, chunk_size, size)
        position = body + chunk_size + (chunk_size & 1)  # chunks are padded to an even size
    if fmt is None:
        raise _fail(path, "truncated or damaged: no format chunk", convert=False)
    raise _fail(path, "truncated or damaged: no audio data chunk", convert=False)


def _file_size(handle: BinaryIO) -> int:
    handle.seek(0, 2)
    size = handle.tell()
    handle.seek(0)
    return size


def _format(path: Path, body: bytes) -> tuple[str, int, int, int]:
    tag, channels, rate, _byte_rate, block_align, bits = struct.unpack("<HHIIHH", body[:16])
    if tag == EXTENSIBLE:
        if len(body) < 40:
            raise _fail(path, "damaged: an EXTENSIBLE format chunk shorter than 40 bytes", convert=False)
        guid = body[24:40]
        if guid[2:] != GUID_TAIL:
            raise _fail(path, "an EXTENSIBLE WAV with a non-standard sub-format")
        tag = struct.unpack("<H", guid[:2])[0]
    if tag == PCM:
        encoding = "pcm"
        if bits not in (8, 16, 24, 32):
            raise _fail(path, f"{bits}-bit integer samples are not supported (8, 16, 24 and 32 are)")
    elif tag == IEEE_FLOAT:
        encoding = "float"
        if bits not in (32, 64):
            raise _fail(path, f"{bits}-bit float samples are not supported (32 and 64 are)")
    else:
        name = OTHER_ENCODINGS.get(tag, f"format tag {tag:#06x}")
        raise _fail(path, f"compressed or unknown encoding ({name}), not PCM")
    if channels == 0:
        raise _fail(path, "damaged: the header says 0 channels", convert=False)
    if rate == 0:
        raise _fail(path, "damaged: the header says a sample rate of 0 Hz", convert=False)
    if not MIN_RATE <= rate <= MAX_RATE:
        raise _fail(path, f"a sample rate of {rate} Hz (expected {MIN_RATE} to {MAX_RATE})")
    if block_align != channels * bits // 8:
        raise _fail(path, f"damaged: {channels} channel(s) of {bits}-bit samples need {channels * bits // 8} "
                          f"bytes per frame, the header says {block_align}", convert=False)
    return encoding, channels, rate, bits


def _data(path: Path, fmt: tuple[str, int, int, int], offset: int, length: int, size: int) -> WavFormat:
    encoding, channels, rate, bits = fmt
    available = size - offset
    if length == STREAMED:
        length = available
    elif length > available:
        raise _fail(path, f"truncated: the header promises {length} bytes of audio, the file holds "
                          f"{available}; re-record or re-export it", convert=False)
    frames = length // (channels * bits // 8)
    if frames == 0:
        raise _fail(path, "holds no audio (0 samples)", convert=False)
    result = WavFormat(encoding, channels, rate, bits, frames, offset)
    if result.duration > MAX_SECONDS:
        raise _fail(path, f"{result.duration / 60:.0f} minutes long; cut out the part to recognize "
                          f"(at most {MAX_SECONDS / 60:.0f} minutes)", convert=False)
    return result


def read_mono(path: str | Path) -> tuple[int, np.ndarray]:
    """The file's rate and its samples as mono int16: channels averaged as real amplitudes (each sample
    scaled to -1..1 by its own type first), then scaled to 16 bits."""
    path = Path(path)
    with _open(path) as handle:
        fmt = _scan(path, handle)
        out = np.empty(fmt.frames, dtype=np.int16)
        handle.seek(fmt.data_offset)
        for start in range(0, fmt.frames, FRAMES_PER_BLOCK):
            count = min(FRAMES_PER_BLOCK, fmt.frames - start)
            try:
                raw = handle.read(count * fmt.block_align)
            except OSError as err:
                raise WavError(f"{path}: cannot read the file: {err.strerror or err}") from None
            if len(raw) < count * fmt.block_align:
                raise _fail(path, "truncated while reading (did it change on disk?)", convert=False)
            out[start:start + count] = to_int16(mix_down(decode(raw, fmt)))
    return fmt.rate, out


def decode(raw: bytes, fmt: WavFormat) -> np.ndarray:
    """Frames of raw little-endian samples -> float32 array (frames, channels) in -1..1."""
    if fmt.encoding == "float":
        data = np.frombuffer(raw, dtype="<f4" if fmt.bits == 32 else "<f8").astype(np.float32)
        data = np.nan_to_num(data, nan=0.0, posinf=1.0, neginf=-1.0)
    elif fmt.bits == 8:
        data = (np.frombuffer(raw, dtype=np.uint8).astype(np.float32) - 128.0) / 128.0
    elif fmt.bits == 16:
        data = np.frombuffer(raw, dtype="<i2").astype(np.float32) / 32768.0
    elif fmt.bits == 24:
        b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        data = ((b[:, 0] << 8 | b[:, 1] << 16 | b[:, 2] << 24) >> 8).astype(np.float32) / 8388608.0
    else:
        data = (np.frombuffer(raw, dtype="<i4").astype(np.float64) / 2147483648.0).astype(np.float32)
    return data.reshape(-1, fmt.channels)


def mix_down(frames: np.ndarray) -> np.ndarray:
    """(frames, channels) -> (frames,): the mean of the channels, which keeps a mono-recorded-as-stereo file
    at its level and cannot clip."""
    return frames[:, 0] if frames.shape[1] == 1 else frames.mean(axis=1, dtype=np.float32)


def to_int16(samples: np.ndarray) -> np.ndarray:
    """-1..1 floats -> int16 (a 16-bit file comes back bit for bit: x / 32768 * 32768)."""
    return np.clip(np.round(samples.astype(np.float64) * 32768.0), -32768, 32767).astype(np.int16)
