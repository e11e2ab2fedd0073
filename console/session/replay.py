"""ReplayEngine: a recorded session played back through the engine's read side, for the TUI.

Why an engine and not a special TUI: the TUI renders ``engine.state`` and logs ``engine.subscribe`` events,
and nothing else (console.engine.api). A replay that keeps that contract shows the panels exactly as the
live engine drove them, with no widget knowing it is a replay. The write side refuses: every motion and
link call returns False and ``motion_refusal()`` gives the reason the main screen shows on a motion key, so
no port is opened, no simulated arm is started and nothing moves, whatever is pressed.

The player walks the recorded events on the loop, in their recorded rhythm scaled by ``speed``: each event
goes through ``StateReplayer`` into the state, then to the listeners as an Event with its recorded time.
Seeking rebuilds the state from the start up to the new position (a state is the sum of its past), without
sending the skipped events to the listeners; a ``replay`` event tells them to repaint.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from console.arm import safety
from console.arm.model import ArmModel
from console.config import Config
from console.errors import UserError
from console.events import Event, EventBus
from console.session.apply import StateReplayer
from console.state import ArmState

__all__ = ["READ_ONLY", "SPEEDS", "ReplayEngine"]

READ_ONLY = "this is a replay of a recorded session: read-only, nothing moves"
MIN_SPEED, MAX_SPEED = 0.125, 16.0
SPEEDS = (MIN_SPEED, MAX_SPEED)


def _refused() -> asyncio.Future[bool]:
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:  # called outside the loop (a test's helper): a future of a fresh loop would never run
        loop = asyncio.new_event_loop()
    future: asyncio.Future[bool] = loop.create_future()
    future.set_result(False)
    return future


class ReplayEngine:
    """``ReplayEngine(config, contents, name)``: an EngineAPI whose state comes from ``contents`` (a
    ``format.LogContents``). ``speed`` scales time; ``start_s`` is where playing begins."""

    def __init__(self, config: Config, contents: Any, name: str, *, speed: float = 1.0, start_s: float = 0.0,
                 paused: bool = False) -> None:
        self.config = config
        self.contents = contents
        self.name = name
        self.model: ArmModel | None = None
        self.poses: Any = None  # nothing is saved from a replay
        self.replay = self
        self._state = ArmState()
        self._bus = EventBus()
        self._events: list[dict[str, Any]] = contents.events
        self._index = 0  # the next event to apply
        self._position = 0.0  # recorded seconds shown so far
        self._speed = min(MAX_SPEED, max(MIN_SPEED, float(speed)))
        self._paused = paused
        self._start_s = max(0.0, float(start_s))
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._clock: tuple[float, float] | None = None  # (loop time, position) when playing resumed
        self._applier: StateReplayer | None = None
        self.ended = False

    # ------------------------------------------------------------------ the read side

    @property
    def state(self) -> ArmState:
        return self._state

    def subscribe(self, callback: Callable[[Event], None]) -> Callable[[], None]:
        return self._bus.subscribe(callback)

    def emit(self, type_: str, **data: Any) -> Event:
        event = Event(type_, self._position, data)
        self._bus.publish(event)
        return event

    def prepare(self) -> None:
        if self.model is not None:
            return
        self.model = ArmModel.from_config(self.config)
        self._reset()

    def _reset(self) -> None:
        assert self.model is not None
        self._state = ArmState()
        self._applier = StateReplayer(self._state, self.model, self.contents.header)
        home = [float(v) for v in self.model.home]
        self._applier.apply({"type": "state", "joints": home, "targets": home})
        self._index, self._position = 0, 0.0

    async def start(self) -> None:
        self.prepare()
        if self._start_s:
            self._seek_to(self._start_s)
        if self._task is None:
            self._task = asyncio.create_task(self._play(), name="replay-player")

    async def shutdown(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
            self._task = None

    def motion_refusal(self) -> str | None:
        return READ_ONLY

    def check_pose(self, joints: list[float]) -> list[str]:
        self.prepare()
        assert self.model is not None
        return list(safety.check_joints(self.model, list(joints)))

    def phrasebook(self) -> dict[str, list[str]]:
        return {}

    # ------------------------------------------------------------------ the write side: refused

    async def connect(self, port: str | None = None) -> bool:
        return False

    async def disconnect(self) -> None:
        return None

    def submit_text(self, text: str, source: str = "keyboard", confidence: float | None = None) -> asyncio.Future[bool]:
        return _refused()

    async def execute(self, text: str, source: str = "script") -> bool:
        return False

    async def wait_idle(self) -> None:
        return None

    def emergency_stop(self, source: str = "keyboard", **detail: Any) -> None:
        return None  # nothing moves in a replay: there is nothing to stop

    def halt(self, source: str = "keyboard", **detail: Any) -> None:
        return None

    def resume(self, source: str = "keyboard") -> bool:
        return False

    def confirm(self, by: str = "operator") -> bool:
        return False

    def cancel(self, by: str = "operator") -> bool:
        return False

    def answer_in(self, text: str) -> bool | None:
        return None

    def jog(self, joint: str, delta_deg: float) -> asyncio.Future[bool]:
        return _refused()

    def jog_cartesian(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> asyncio.Future[bool]:
        return _refused()

    def gripper(self, action: str) -> asyncio.Future[bool]:
        return _refused()

    def home(self) -> asyncio.Future[bool]:
        return _refused()

    def undo(self) -> asyncio.Future[bool]:
        return _refused()

    def goto_pose(self, name: str) -> asyncio.Future[bool]:
        return _refused()

    def save_pose(self, name: str, source: str = "keyboard") -> bool:
        return False

    def set_speed(self, percent: int, source: str = "keyboard") -> bool:
        return False

    def start_recording(self, name: str, live: bool = False) -> bool:
        return False

    def record_step(self) -> bool:
        return False

    def stop_recording(self) -> bool:
        return False

    def cancel_recording(self) -> bool:
        return False

    def play_sequence(self, name: str, loops: int = 1) -> asyncio.Future[bool]:
        return _refused()

    # calibration: a replay has no servo to move and no board to ask
    def hold_pulse(self, joint: str, pulse_us: int, speed_us_s: float | None = None,
                   window: tuple[int, int] = (500, 2500)) -> asyncio.Future[bool]:
        return _refused()

    def voice_paused(self, reason: str | None) -> None:
        return None

    async def board_pulse(self, joint: str, timeout: float = 1.0) -> int | None:
        return None

    async def board_limits(self, timeout: float = 2.0) -> list[tuple[int, int]] | None:
        return None

    async def store_board_limits(self, windows: Any, timeout: float = 3.0) -> list[tuple[int, int]]:
        raise UserError(READ_ONLY)

    def save_calibration(self, specs: Any, now: Any = None) -> dict[str, Any]:
        raise UserError(READ_ONLY)

    async def set_listening(self, mode: str) -> bool:
        return False

    def push_to_talk(self, active: bool) -> None:
        return None

    async def play_wav(self, path: str | Path, realtime: bool = True, wait: bool = True) -> bool:
        return False

    async def use_voice_profile(self, name: str) -> str | None:
        return READ_ONLY

    # ------------------------------------------------------------------ the player (ReplayControls)

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def position_s(self) -> float:
        return self._position

    @property
    def duration_s(self) -> float:
        return float(self.contents.duration_s)

    @property
    def skipped_lines(self) -> int:
        return len(self.contents.skipped)

    def describe(self) -> str:
        where = f"{self._position:6.1f} / {self.duration_s:.1f} s  x{self._speed:g}"
        mode = "ended" if self.ended else ("paused" if self._paused else "playing")
        skipped = f"  {self.skipped_lines} unreadable line(s) skipped" if self.skipped_lines else ""
        return f"{self.name}  {where}  {mode}{skipped}"

    def toggle_pause(self) -> None:
        self._paused = not self._paused
        self._changed()

    def step(self) -> None:
        self._paused = True
        if self._index < len(self._events):
            self._apply_next(publish=True)
        self._changed()

    def seek(self, delta_s: float) -> None:
        self._seek_to(self._position + float(delta_s))
        self._changed()

    def change_speed(self, factor: float) -> None:
        self._speed = min(MAX_SPEED, max(MIN_SPEED, self._speed * float(factor)))
        self._changed()

    def _changed(self) -> None:
        self._clock = None
        self._wake.set()
        self.emit("replay", position_s=round(self._position, 3), speed=self._speed, paused=self._paused)

    def _seek_to(self, target: float) -> None:
        target = min(max(0.0, target), self.duration_s)
        if target < self._position:
            self._reset()
        while self._index < len(self._events) and float(self._events[self._index]["t"]) <= target:
            self._apply_next(publish=False)
        self._position = target
        self.ended = self._index >= len(self._events)

    def _apply_next(self, *, publish: bool) -> None:
        assert self._applier is not None
        event = self._events[self._index]
        self._index += 1
        self._position = max(self._position, float(event["t"]))
        self._applier.apply(event)
        self.ended = self._index >= len(self._events)
        if publish:
            data = {k: v for k, v in event.items() if k not in ("type", "t")}
            self._bus.publish(Event(str(event["type"]), float(event["t"]), data))

    async def _play(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            self._wake.clear()
            if self._paused or self._index >= len(self._events):
                self.ended = self._index >= len(self._events)
                await self._wake.wait()
                continue
            if self._clock is None:
                self._clock = (loop.time(), self._position)
            started, base = self._clock
            now = base + (loop.time() - started) * self._speed
            due = float(self._events[self._index]["t"])
            if due > now:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), (due - now) / self._speed)
                continue
            while self._index < len(self._events) and float(self._events[self._index]["t"]) <= now:
                self._apply_next(publish=True)
            self._position = max(self._position, min(now, self.duration_s))
