"""The noisy copies enrollment adapts to besides each take (console/voice/noise_copies.py): their SNR is the
one asked for, their noise has its colour, a rebuild makes the same copies, and a profile records them."""

from __future__ import annotations

import numpy as np
import pytest

from console.voice import enrollment
from console.voice.noise_copies import DEFAULT_COPIES, NoiseCopy, coloured_noise, noisy_copy, speech_rms, with_copies

RATE = 16000


def a_take(seconds: float = 1.5) -> np.ndarray:
    """Half a second of silence around a second of a voiced-like signal (harmonics of 140 Hz)."""
    t = np.arange(int(RATE * 1.0)) / RATE
    voiced = sum(np.sin(2 * np.pi * 140 * k * t) / k for k in range(1, 12)) * 4000
    pad = np.zeros(int(RATE * (seconds - 1.0) / 2))
    return np.concatenate([pad, voiced, pad]).astype(np.int16)


def low_share(noise: np.ndarray, below_hz: float = 500.0) -> float:
    """The share of the noise's power below ``below_hz``."""
    power = np.abs(np.fft.rfft(noise)) ** 2
    freqs = np.fft.rfftfreq(noise.size, 1 / RATE)
    return float(power[freqs < below_hz].sum() / power.sum())


@pytest.mark.parametrize("copy", [NoiseCopy("white", 20.0), NoiseCopy("brown", 15.0), NoiseCopy("brown", 10.0)])
def test_a_copy_has_the_noise_at_the_snr_asked_for(copy):
    take = a_take()
    noisy = noisy_copy(take, copy, seed=3)
    noise = noisy.astype(np.float64) - take
    measured = 20 * np.log10(speech_rms(take) / np.sqrt(np.mean(noise**2)))
    assert abs(measured - copy.snr_db) < 0.5
    assert noisy.dtype == np.int16 and noisy.size == take.size


def test_the_colours_differ_where_a_room_differs():
    white, brown = coloured_noise("white", RATE * 2, 0), coloured_noise("brown", RATE * 2, 0)
    assert low_share(white) < 0.1  # flat: 500 Hz of 8 kHz is 6 %
    assert low_share(brown) > 0.6  # rumble: most of its power is low
    for noise in (white, brown):
        assert abs(np.sqrt(np.mean(noise**2)) - 1.0) < 1e-6
        assert abs(np.mean(noise)) < 0.05  # no drift: a random walk left alone wanders off like DC
    with pytest.raises(ValueError, match="unknown noise colour"):
        coloured_noise("pink", 100, 0)


def test_copies_are_the_same_on_a_rebuild_and_differ_between_takes():
    take = a_take()
    first, again, other = with_copies(take, DEFAULT_COPIES, 7), with_copies(take, DEFAULT_COPIES, 7), \
        with_copies(take, DEFAULT_COPIES, 8)
    assert [s for s, _ in first] == [c.suffix for c in DEFAULT_COPIES]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(first, again))
    assert not any(np.array_equal(a, b) for (_, a), (_, b) in zip(first, other))


def test_the_adaptation_gets_every_take_then_its_copies():
    takes = [enrollment.Take("p01", "open the gripper", speech=a_take()),
             enrollment.Take("p02", "wave", speech=a_take(1.2))]
    utterances = enrollment._utterances(takes, DEFAULT_COPIES, lambda *fields: fields)
    ids = [u[0] for u in utterances]
    assert ids[:2] == ["p01", "p02"] and len(ids) == 2 * (1 + len(DEFAULT_COPIES))
    assert {f"p01-{c.suffix}" for c in DEFAULT_COPIES} <= set(ids)
    assert all(u[1] == "open the gripper" for u in utterances if u[0].startswith("p01"))
    assert np.array_equal(utterances[0][2], takes[0].speech)  # the take itself, untouched
    assert enrollment._utterances(takes, (), lambda *fields: fields) == [(t.id, t.text, t.speech) for t in takes]
