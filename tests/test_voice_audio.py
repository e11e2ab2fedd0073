"""Audio sources without a sound card: WAV conversion, resampling, pacing, raw PCM on stdin, and the clear
errors when PortAudio or a device is missing."""

from __future__ import annotations

import io
import subprocess
import sys
import time
import wave

import numpy as np
import pytest

from console.errors import UserError
from console.voice import audio
from tests.fixtures.audio import write_clip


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
    code = f"""
import sys, asyncio
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "sounddevice":
            raise OSError("PortAudio library not found")
sys.meta_path.insert(0, Block())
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
