"""Noisy copies of enrollment takes: one profile that fits its speaker in a quiet room and in a noisy one.

People enroll once, usually in a quiet moment, then use the arm beside a fan, a printer, a radio. A profile
adapted to clean takes only learns clean speech, and at 20 dB SNR most of its gain is gone. So adaptation
also learns from copies of every take with noise added at a known SNR (multi-condition training): the
decoder's noise removal and the model see, at enrollment, the kind of input they get in use.

The noise here is white and brown (a random walk: rumble, most energy low) at fixed seeds. It is not the
benchmark's pink noise on purpose, so the benchmark's 20 dB figures measure how far this generalizes, not
how well it was fitted. Pure numpy: no audio device, no files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

FRAME = 320  # 20 ms at 16 kHz: the frames speech energy is measured over
ACTIVE_DB = 30.0  # frames within this of the loudest count as speech


@dataclass(frozen=True)
class NoiseCopy:
    """One noisy copy of every take: ``colour`` ("white" or "brown") at ``snr_db`` below the speech."""

    colour: str
    snr_db: float

    @property
    def suffix(self) -> str:
        return f"{self.colour}{self.snr_db:g}db"


DEFAULT_COPIES: tuple[NoiseCopy, ...] = (
    NoiseCopy("brown", 10.0), NoiseCopy("white", 15.0), NoiseCopy("brown", 20.0))
"""What ``armconsole train`` adds to each take (docs/voice.md, "Enrolling for a noisy room")."""


def speech_rms(samples: np.ndarray) -> float:
    """RMS over the 20 ms frames within 30 dB of the loudest: the speech's level, not the silence around it
    (the SNR of a clip is measured against this)."""
    x = np.asarray(samples, dtype=np.float64)
    frames = x[: x.size // FRAME * FRAME].reshape(-1, FRAME)
    if frames.size == 0:
        return 0.0
    energy = np.mean(frames**2, axis=1)
    active = energy[energy > energy.max() * 10 ** (-ACTIVE_DB / 10)]
    return float(np.sqrt(np.mean(active))) if active.size else 0.0


def coloured_noise(colour: str, n: int, seed: int) -> np.ndarray:
    """``n`` samples of white or brown noise, unit RMS, the same for the same seed."""
    rng = np.random.default_rng(seed)
    white = rng.normal(size=n)
    if colour == "white":
        noise = white
    elif colour == "brown":
        walk = np.cumsum(white)
        # a leaky random walk: without the leak it drifts off like DC; this keeps its -6 dB/octave above ~20 Hz
        noise = walk - _moving_mean(walk, 800)
    else:
        raise ValueError(f"unknown noise colour {colour!r} (white or brown)")
    return noise / (np.sqrt(np.mean(noise**2)) + 1e-12)


def noisy_copy(samples: np.ndarray, copy: NoiseCopy, seed: int) -> np.ndarray:
    """``samples`` (int16) with ``copy``'s noise added at its SNR below the speech, clipped to int16."""
    x = np.asarray(samples, dtype=np.float64)
    level = speech_rms(x) / (10 ** (copy.snr_db / 20))
    noisy = x + coloured_noise(copy.colour, x.size, seed) * level
    return np.clip(np.round(noisy), -32768, 32767).astype(np.int16)


def with_copies(samples: np.ndarray, copies: Sequence[NoiseCopy], seed: int) -> list[tuple[str, np.ndarray]]:
    """(suffix, samples) for each copy of one take (seeded per take and copy, so a rebuild is identical)."""
    return [(copy.suffix, noisy_copy(samples, copy, seed * 31 + i)) for i, copy in enumerate(copies)]


def _moving_mean(x: np.ndarray, width: int) -> np.ndarray:
    if x.size == 0:
        return x
    kernel = np.ones(min(width, x.size)) / min(width, x.size)
    return np.convolve(x, kernel, mode="same")
