"""A raw-pulse tracker: one servo channel moved slowly toward a pulse width, the others held (pure).

The calibration screen moves servos by pulse width because their angle is exactly what is not known yet.
It still goes through the one setpoint scheduler (the executor streams this tracker like a held jog key's
``JogTracker``), so stops, the deadman and the frame clock are the same as for every other motion.

Why slow and one channel: an uncalibrated joint may be anywhere near its mechanical end, so the tracker
moves one channel at ``speed_us_s`` (about 20 deg/s on an HS-422 by default), ramps with ``accel_us_s2``, and
never leaves 500-2500 us or the window it is given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from console.arm.calibration import PULSE_MAX_US, PULSE_MIN_US, clamp_pulse

#: Default raw speed (us/s): about 20 deg/s at 10 us/deg (an HS-422 can do about 280 deg/s).
RAW_SPEED_US_S = 200.0
RAW_ACCEL_US_S2 = 600.0


class PulseTracker:
    """Moves ``channel`` from ``start[channel]`` toward ``target`` (us); the other channels keep ``start``.

    ``pulses`` is the last sample (by channel, whole microseconds); ``target`` may be moved while it runs
    (``retarget``: a held key). ``problem`` is always None (kept for the executor's tracker interface):
    unsafe targets are clamped into ``window`` instead.
    """

    def __init__(self, start: Sequence[int], channel: int, target: float, dt: float,
                 speed_us_s: float = RAW_SPEED_US_S, accel_us_s2: float = RAW_ACCEL_US_S2,
                 window: tuple[int, int] = (PULSE_MIN_US, PULSE_MAX_US)) -> None:
        self.channel = channel
        self.window = (max(PULSE_MIN_US, int(window[0])), min(PULSE_MAX_US, int(window[1])))
        base = [int(v) for v in start]
        self.position = float(clamp_pulse(base[channel] or target, *self.window))
        base[channel] = int(round(self.position))
        self.pulses: list[int] = base
        self.target = float(clamp_pulse(target, *self.window))
        self.v = 0.0
        self.speed = float(speed_us_s)
        self.accel = float(accel_us_s2)
        self.dt = dt
        self.problem: str | None = None
        self._first = True

    def retarget(self, target: float) -> None:
        self.target = float(clamp_pulse(target, *self.window))

    def step(self) -> bool:
        """Advance one frame; False once the channel rests on the target."""
        error = self.target - self.position
        if abs(error) < 0.5 and abs(self.v) < 1e-6:
            if self._first:  # one frame at least: the channel is driven where it is (the board may be off)
                self._first = False
                return True
            return False
        self._first = False
        wanted = math.copysign(min(self.speed, math.sqrt(2.0 * self.accel * abs(error))), error)
        change = max(-self.accel * self.dt, min(self.accel * self.dt, wanted - self.v))
        self.v += change
        move = self.v * self.dt
        if abs(move) >= abs(error) or (move != 0 and math.copysign(1, move) != math.copysign(1, error)):
            move, self.v = error, 0.0
        self.position += move
        self.pulses[self.channel] = int(round(self.position))
        return True

    @property
    def pulse(self) -> int:
        return self.pulses[self.channel]
