"""Audio sources without a sound card: WAV conversion, resampling, pacing, raw PCM on stdin, and the clear
errors when PortAudio or a device is missing."""

from __future__ import annotations

import io
import struct
import subprocess
import sys
import time
import wave

import numpy as np
import pytest

from console.errors import UserError
from console.voice import audio
from tests.fixtures.audio import write_clip
from tests.helpers import WITHOUT_PORTAUDIO, require_tool


def tone(freq: float, seconds: float, rate: int, amplitude: float = 0.5) -> np.ndarray:
    t = np.arange(int(seconds * rate)) / rate
    return (amplitude * 32767 * np.sin(2 * np.pi * freq * t)).astype(np.int16)


def dominant_frequency(samples: np.ndarray, rate: int = 16000) -> float:
    spectrum = np.abs(np.fft.rfft(samples.astype(np.float64) * np.hanning(samples.size)))
    return float(np.argmax(spectrum) * rate / samples.size)


def write_wav(path, samples: np.ndarray, rate: int, channels: int = 1, width: int = 2):
    with wave.open(str(path), "wb") as wav:
        wav.setnchannels(channels)
        wav.setsampwidth(width)
        wav.setframerate(rate)
        wav.writeframes(samples.tobytes())
    return path


@pytest.mark.parametrize("rate", [8000, 22050, 44100, 48000])
def test_wav_of_any_rate_becomes_16k_with_the_same_pitch_and_length(tmp_path, rate):
    path = write_wav(tmp_path / "t.wav", tone(440, 1.0, rate), rate)
    samples = audio.read_wav(path)
    assert samples.dtype == np.int16
    assert abs(samples.size - 16000) <= 2
    assert abs(dominant_frequency(samples[1000:-1000]) - 440) < 5


def test_stereo_is_averaged_to_mono(tmp_path):
    left = tone(440, 0.5, 16000)
    stereo = np.stack([left, -left], axis=1).reshape(-1)  # opposite phases cancel
    path = write_wav(tmp_path / "s.wav", stereo, 16000, channels=2)
    assert np.abs(audio.read_wav(path)).max() <= 1


def test_downsampling_filters_out_what_would_alias(tmp_path):
    # 12 kHz cannot exist at 16 kHz: without the low-pass it would fold back to 4 kHz at full strength
    path = write_wav(tmp_path / "hi.wav", tone(12000, 0.5, 48000), 48000)
    assert audio.level_dbfs(audio.read_wav(path)) < -35


def test_streaming_resampler_matches_whole_signal_conversion():
    x = tone(300, 1.0, 48000)
    whole = audio.resample(x, 48000)
    stream = audio.Resampler(48000)
    pieces = np.concatenate([stream.process(x[i:i + 1440]) for i in range(0, x.size, 1440)])
    n = min(whole.size, pieces.size)
    assert abs(whole.size - pieces.size) <= 1
    assert np.max(np.abs(whole[:n].astype(int) - pieces[:n].astype(int))) <= 1


def test_level_dbfs():
    assert audio.level_dbfs(np.zeros(480, dtype=np.int16)) == audio.SILENCE_DBFS
    full_square = np.full(480, 32767, dtype=np.int16)
    assert audio.level_dbfs(full_square) == pytest.approx(0.0, abs=0.01)
    assert audio.level_dbfs(tone(1000, 0.1, 16000, amplitude=0.1)) == pytest.approx(-23.0, abs=0.2)


def test_not_a_wav_is_a_user_error_that_says_how_to_convert(tmp_path):
    bad = tmp_path / "notes.wav"
    bad.write_text("hello")
    with pytest.raises(UserError, match="sox"):
        audio.WavSource(bad)
    with pytest.raises(UserError, match="no such file"):
        audio.WavSource(tmp_path / "missing.wav")


async def test_wav_source_blocks_are_30ms_with_increasing_times(tmp_path):
    path = write_clip(tmp_path / "t.wav", tone(440, 1.0, 16000))
    blocks = [b async for b in audio.WavSource(path)]
    assert all(b.samples.size == 480 for b in blocks[:-1])
    assert sum(b.samples.size for b in blocks) == 16000
    assert blocks[0].audio_time == pytest.approx(0.03)
    assert blocks[-1].audio_time == pytest.approx(1.0)
    assert blocks[0].level_dbfs == pytest.approx(-9.0, abs=0.5)


async def test_realtime_wav_source_is_paced_like_a_live_input(tmp_path):
    path = write_clip(tmp_path / "t.wav", tone(440, 0.6, 16000))
    t0 = time.monotonic()
    count = 0
    async for _ in audio.WavSource(path, realtime=True):
        count += 1
    assert time.monotonic() - t0 >= 0.55
    assert count == 20


async def test_closing_a_source_ends_the_iteration(tmp_path):
    path = write_clip(tmp_path / "t.wav", tone(440, 1.0, 16000))
    source = audio.WavSource(path)
    got = 0
    async for _ in source:
        got += 1
        if got == 3:
            source.close()
    assert got == 3


async def test_stdin_source_reads_raw_pcm_and_resamples():
    pcm = tone(500, 0.5, 8000).astype("<i2").tobytes() + b"\x01"  # an odd trailing byte is ignored
    blocks = [b async for b in audio.StdinSource(rate=8000, stream=io.BytesIO(pcm))]
    samples = np.concatenate([b.samples for b in blocks])
    assert abs(samples.size - 8000) <= 70
    assert abs(dominant_frequency(samples) - 500) < 10
    assert blocks[-1].audio_time == pytest.approx(samples.size / 16000)


def test_file_input_works_without_portaudio(tmp_path):
    """Hide sounddevice (as on a machine without libportaudio2): files still decode, the mic says why not."""
    path = write_clip(tmp_path / "t.wav", tone(440, 0.3, 16000))
    code = WITHOUT_PORTAUDIO + f"""
import asyncio
from console.voice import audio
async def main():
    n = len([b async for b in audio.WavSource({str(path)!r})])
    try:
        async for _ in audio.MicrophoneSource():
            pass
    except audio.AudioUnavailable as err:
        print(n, "|", err)
asyncio.run(main())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    count, message = out.stdout.split("|", 1)
    assert int(count) == 10
    assert "PortAudio" in message and "libportaudio2" in message


async def test_a_missing_device_is_audio_unavailable_with_advice():
    with pytest.raises(audio.AudioUnavailable, match="no input device"):
        async for _ in audio.MicrophoneSource(device="no such microphone 4711"):
            pass


async def test_a_microphone_that_appears_after_portaudio_started_is_found(pulse_microphone, monkeypatch):
    """PortAudio lists devices once, at initialisation: a microphone (or sound server) that comes up later
    must still be found when the console opens it, not reported missing until a restart."""
    import sounddevice as sd

    # Bring PortAudio up while no microphone exists: the sound server is out of reach (private API, only to
    # set the scene; MicrophoneSource must cope without it).
    server = pulse_microphone.env["PULSE_SERVER"]
    monkeypatch.setenv("PULSE_SERVER", "unix:/nonexistent/armtest")
    sd._terminate()
    sd._initialize()
    with pytest.raises((ValueError, sd.PortAudioError)):
        sd.query_devices(None, kind="input")

    monkeypatch.setenv("PULSE_SERVER", server)  # the microphone is plugged in
    async for block in audio.MicrophoneSource():
        assert block.samples.size > 0
        break


# ------------------------------------------------------------------------------------ every WAV a user has

GUID_TAIL = b"\x00\x00\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71"


def riff(fmt: bytes, data: bytes, *, before_data: bytes = b"", data_size: int | None = None) -> bytes:
    size = len(data) if data_size is None else data_size
    body = b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + before_data + b"data" + struct.pack("<I", size)
    body += data
    return b"RIFF" + struct.pack("<I", len(body)) + body


def fmt_chunk(tag: int, channels: int, rate: int, bits: int, extensible: bool = False) -> bytes:
    block = channels * bits // 8
    head = struct.pack("<HHIIHH", 0xFFFE if extensible else tag, channels, rate, rate * block, block, bits)
    if not extensible:
        return head
    return head + struct.pack("<HHI", 22, bits, 0) + struct.pack("<H", tag) + GUID_TAIL


def encode(x: np.ndarray, encoding: str, bits: int) -> bytes:
    """float -1..1 frames (N, channels) -> little-endian sample bytes."""
    if encoding == "float":
        return x.astype("<f4" if bits == 32 else "<f8").tobytes()
    if bits == 8:
        return np.clip(np.round(x * 128 + 128), 0, 255).astype(np.uint8).tobytes()
    full = 2 ** (bits - 1)
    ints = np.clip(np.round(x * full), -full, full - 1).astype(np.int64)
    if bits == 24:
        b = ints.reshape(-1).astype("<i4").view(np.uint8).reshape(-1, 4)[:, :3]
        return b.tobytes()
    return ints.astype({16: "<i2", 32: "<i4"}[bits]).tobytes()


SIGNAL = tone(440, 0.25, 16000, amplitude=0.5).astype(np.float64) / 32768.0


@pytest.mark.parametrize("extensible", [False, True], ids=["plain", "EXTENSIBLE"])
@pytest.mark.parametrize(("encoding", "bits", "tolerance"), [
    ("pcm", 8, 260), ("pcm", 16, 0), ("pcm", 24, 1), ("pcm", 32, 1), ("float", 32, 1), ("float", 64, 1)])
def test_every_pcm_and_float_layout_reads_as_the_same_signal(tmp_path, encoding, bits, tolerance, extensible):
    tag = 3 if encoding == "float" else 1
    path = tmp_path / "x.wav"
    path.write_bytes(riff(fmt_chunk(tag, 1, 16000, bits, extensible), encode(SIGNAL[:, None], encoding, bits)))
    expected = np.round(SIGNAL * 32768).astype(np.int16)
    got = audio.read_wav(path)
    assert got.dtype == np.int16 and got.size == expected.size
    assert np.max(np.abs(got.astype(int) - expected)) <= tolerance


@pytest.mark.parametrize("channels", [2, 3, 6])
def test_the_mix_down_keeps_the_level_of_a_signal_on_every_channel(tmp_path, channels):
    frames = np.repeat(SIGNAL[:, None], channels, axis=1)
    path = tmp_path / "multi.wav"
    path.write_bytes(riff(fmt_chunk(1, channels, 16000, 16), encode(frames, "pcm", 16)))
    got = audio.read_wav(path)
    assert np.max(np.abs(got.astype(int) - np.round(SIGNAL * 32768))) <= 1  # not clipped to full scale
    assert audio.level_dbfs(got) == pytest.approx(audio.level_dbfs(np.round(SIGNAL * 32768)), abs=0.01)


def test_a_signal_on_one_channel_of_two_comes_back_at_half_amplitude(tmp_path):
    frames = np.stack([SIGNAL, np.zeros_like(SIGNAL)], axis=1)
    path = tmp_path / "left.wav"
    path.write_bytes(riff(fmt_chunk(1, 2, 16000, 24, extensible=True), encode(frames, "pcm", 24)))
    assert np.max(np.abs(audio.read_wav(path).astype(int) - np.round(SIGNAL * 16384))) <= 1


def test_to_mono_int16_scales_each_type_before_averaging():
    x = tone(440, 0.1, 16000, amplitude=0.5)
    stereo = np.stack([x, x], axis=1)
    np.testing.assert_array_equal(audio.to_mono_int16(stereo), x)  # int16 stereo: no clipping to full scale
    np.testing.assert_array_equal(audio.to_mono_int16(x), x)
    wide = stereo.astype(np.int32) << 16
    assert np.max(np.abs(audio.to_mono_int16(wide).astype(int) - x)) <= 1
    assert np.max(np.abs(audio.to_mono_int16(stereo / 32768.0).astype(int) - x)) <= 1


def test_chunks_around_the_data_and_a_streamed_size_are_read(tmp_path):
    data = encode(SIGNAL[:, None], "pcm", 16)
    listed = riff(fmt_chunk(1, 1, 16000, 16), data, before_data=b"LIST" + struct.pack("<I", 3) + b"abc\x00")
    (tmp_path / "list.wav").write_bytes(listed)
    (tmp_path / "streamed.wav").write_bytes(riff(fmt_chunk(1, 1, 16000, 16), data, data_size=0xFFFFFFFF))
    for name in ("list.wav", "streamed.wav"):
        assert audio.read_wav(tmp_path / name).size == SIGNAL.size, name


BAD_FILES = [
    (riff(fmt_chunk(1, 1, 16000, 16), b"\x00" * 100, data_size=1000), "truncated: the header promises 1000 bytes"),
    (riff(fmt_chunk(1, 1, 0, 16), b"\x00" * 100), "damaged: the header says a sample rate of 0 Hz"),
    (riff(fmt_chunk(1, 1, 50, 16), b"\x00" * 100), "a sample rate of 50 Hz (expected 1000 to 1000000)"),
    (riff(fmt_chunk(1, 0, 16000, 16), b"\x00" * 100), "damaged: the header says 0 channels"),
    (riff(fmt_chunk(1, 1, 16000, 12), b"\x00" * 100), "12-bit integer samples are not supported"),
    (riff(fmt_chunk(3, 1, 16000, 16), b"\x00" * 100), "16-bit float samples are not supported"),
    (riff(fmt_chunk(7, 1, 8000, 8), b"\x00" * 100), "compressed or unknown encoding (mu-law), not PCM"),
    (riff(fmt_chunk(0x55, 1, 8000, 16, extensible=True), b"\x00" * 100), "compressed or unknown encoding (MP3)"),
    (riff(fmt_chunk(1, 1, 16000, 16), b""), "holds no audio (0 samples)"),
    (b"RIFF\x10\x00\x00\x00WAVEjunk\x00\x00\x00\x00", "truncated or damaged: no format chunk"),
    (b"RIFF" + b"\x00" * 4 + b"WAVE" + b"data\x04\x00\x00\x00abcd", "the audio data comes before its format chunk"),
    (b"RF64\xff\xff\xff\xffWAVE", "an RF64 (over 4 GB) WAV file"),
    (b"ID3\x03\x00" + b"\x00" * 100, "not a PCM WAV file (no RIFF/WAVE header)"),
    (b"", "an empty file, not a WAV file"),
]


@pytest.mark.parametrize(("data", "message"), BAD_FILES, ids=[message[:40] for _, message in BAD_FILES])
def test_a_file_that_is_not_a_readable_wav_is_one_line_naming_it(tmp_path, data, message):
    path = tmp_path / "bad.wav"
    path.write_bytes(data)
    for read in (audio.read_wav, audio.check_wav, audio.WavSource):
        with pytest.raises(UserError) as err:
            read(path)
        assert str(err.value).startswith(f"{path}: {message}") and "\n" not in str(err.value)


def test_a_directory_or_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(UserError, match=r"is a directory, not a WAV file$"):
        audio.read_wav(tmp_path)
    with pytest.raises(UserError, match=r"missing.wav: no such file$"):
        audio.check_wav(tmp_path / "missing.wav")


def test_sox_extensible_and_float_files_read_like_the_16_bit_original(tmp_path):
    require_tool("sox")
    original = write_wav(tmp_path / "t.wav", tone(440, 0.5, 16000), 16000)
    reference = audio.read_wav(original)
    for name, options in {"24.wav": ["-b", "24"], "32.wav": ["-b", "32"], "f.wav": ["-e", "floating-point"],
                          "st.wav": ["-c", "2"], "five.wav": ["-c", "5", "-b", "24"]}.items():
        converted = tmp_path / name
        subprocess.run(["sox", str(original), *options, str(converted)], check=True, capture_output=True)
        got = audio.read_wav(converted)
        assert got.size == reference.size and np.max(np.abs(got.astype(int) - reference)) <= 1, name
