"""Hold-to-jog without key releases: a deadman on the key's autorepeat, and the selectable step sizes.

Terminals send no key-release events, only the key again and again while it is
held (autorepeat, typically every 30-50 ms after a 250-600 ms delay). So:

- one press is one step of the selected size (a tap nudges the joint);
- presses arriving less than ``timeout_s`` apart are a *hold*: each one adds a
  step, the engine streams toward the growing target;
- when a hold's repeats stop for ``timeout_s`` (the key was let go, or the SSH
  link stalled) the deadman fires and the engine halts where the arm is, so the
  arm never runs on toward steps that piled up ahead of it.

The timer is a one-shot Textual timer on the UI loop. It only ends a jog; the
firmware's own heartbeat watchdog is what protects the arm if the whole process
stalls.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

JOINT_STEPS_DEG = (1.0, 2.0, 5.0, 10.0)
CARTESIAN_STEPS_MM = (1.0, 5.0, 10.0, 20.0)
DEFAULT_STEP_INDEX = 2
DEADMAN_TIMEOUT_S = 0.5


class JogSteps:
    """The selected jog step: one index into both step tables, moved with [ and ].

    The config's ``[motion] jog_step_deg`` / ``cartesian_step_mm`` pick the
    starting step; a value not in the tables is added to them.
    """

    def __init__(self, joint_deg: float | None = None, cartesian_mm: float | None = None) -> None:
        self.joint_steps = sorted(set(JOINT_STEPS_DEG) | ({float(joint_deg)} if joint_deg else set()))
        self.cartesian_steps = sorted(set(CARTESIAN_STEPS_MM) | ({float(cartesian_mm)} if cartesian_mm else set()))
        start = float(joint_deg) if joint_deg else JOINT_STEPS_DEG[DEFAULT_STEP_INDEX]
        self.index = self.joint_steps.index(start)

    def change(self, delta: int) -> None:
        self.index = min(len(self.joint_steps) - 1, max(0, self.index + delta))

    @property
    def joint_deg(self) -> float:
        return self.joint_steps[self.index]

    @property
    def cartesian_mm(self) -> float:
        """The fingertip step at the same rank as the joint step (the tables may differ in length)."""
        rank = self.index / max(1, len(self.joint_steps) - 1)
        return self.cartesian_steps[round(rank * (len(self.cartesian_steps) - 1))]

    def describe(self) -> str:
        return f"{self.joint_deg:g}°/{self.cartesian_mm:g}mm"


class Deadman:
    """Calls ``release()`` when a held jog key stops repeating; taps are left to finish their step.

    ``set_timer(delay, callback) -> timer`` is the app's one-shot timer factory
    (a timer has ``stop()``); injected so the logic is testable on its own.
    """

    def __init__(
        self,
        set_timer: Callable[[float, Callable[[], None]], Any],
        release: Callable[[], None],
        timeout_s: float = DEADMAN_TIMEOUT_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._set_timer = set_timer
        self._release = release
        self.timeout_s = timeout_s
        self._clock = clock
        self._key: str | None = None
        self._last = -1e9
        self._held = False
        self._timer: Any = None
        self.releases = 0

    def pressed(self, key: str) -> None:
        now = self._clock()
        if key == self._key and now - self._last < self.timeout_s:
            self._held = True
        elif key != self._key and self._held:
            self._fire()  # another key while holding: end the old hold first
        self._key, self._last = key, now
        if self._timer is not None:
            self._timer.stop()
        self._timer = self._set_timer(self.timeout_s, self._expired)

    def _expired(self) -> None:
        self._timer = None
        if self._held:
            self._fire()
        self._key = None

    def _fire(self) -> None:
        self._held = False
        self.releases += 1
        self._release()

    @property
    def holding(self) -> bool:
        return self._held
