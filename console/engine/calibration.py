"""What the calibration screen asks of the engine: raw-pulse moves, a voice pause, the board's limits, saving.

A mixin of ``Engine`` (console/engine/core.py) so the facade stays one class without growing past its size.

- ``hold_pulse`` moves one servo by pulse width through the same motion path as a held jog key (the
  dispatcher's take-over, ``MotionControl.follow``, the executor and the link's one streamer thread), so
  e-stop, halt and the TUI's deadman act on it exactly as on jogging. Presses while it moves retarget it.
- ``voice_paused(reason)`` makes the dispatcher refuse every voice intent with that reason (stop words still
  stop: stopping is the safe error); the state carries the reason for the voice panel.
- ``board_limits`` / ``store_board_limits``: the board's pulse limits in its EEPROM; what is returned is
  what the board acknowledged and reports, never what was sent.
- ``save_calibration``: the new ``[servo.*]`` / ``[joints.*]`` into the config file the console was started
  with (console/calibration_store.py: backup, atomic replace, comments kept).
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from console.arm.calibration import PULSE_MAX_US, PULSE_MIN_US, CalibrationError, check_pulse
from console.arm.model import JOINTS, JointSpec
from console.arm.pulse_jog import RAW_SPEED_US_S, PulseTracker

if TYPE_CHECKING:
    from console.engine.core import Engine


class CalibrationControls:
    """The calibration part of the engine's public interface (see console/engine/api.py)."""

    _pulse_wanted: tuple[Any, ...] | None = None  # the latest raw move asked for and not started yet
    _pulse_worker: asyncio.Task[None] | None = None

    async def _pulse_moves(self: Engine) -> None:
        """The one raw-pulse worker: runs the latest request, then the next one asked meanwhile, one at a
        time, so a move's confirmation on the board never overlaps the next move's frames."""
        while self._pulse_wanted is not None:
            channel, pulse, speed, window, label, waiters = self._pulse_wanted
            self._pulse_wanted = None
            done: asyncio.Future[bool] = asyncio.get_running_loop().create_future()
            try:
                await self._pulse_move(channel, pulse, speed, window, label, done)
            except Exception as err:  # noqa: BLE001 - a move that failed is refused; the worker goes on
                self.fail(f"{label}: {err}")
            ok = bool(done.result()) if done.done() else False
            for waiter in waiters:
                if not waiter.done():
                    waiter.set_result(ok)
        self._pulse_worker = None

    async def _pulse_move(self: Engine, channel: int, pulse: int, speed: float, window: tuple[int, int],
                          label: str, done: asyncio.Future[bool]) -> None:
        dispatcher, motion = self.dispatcher, self.motion
        await dispatcher.preempt()
        refusal = motion.refusal()
        if refusal:
            dispatcher._refuse(done, label, refusal, "keyboard")
            return
        # Where the board is heading (its STATUS targets): an earlier raw move still interpolating goes on to
        # its end instead of freezing where its servo was; a halted move starts where the servo stopped (a
        # hold sets the targets there); channels that are off stay off. Without targets (SSC-32), the
        # outputs; without an answer, the pulses last sent.
        status = await self._links.board_status(timeout=1.0)
        start = _heading(status)
        if not start or len(start) != len(JOINTS):
            start = [int(self.state.pulses_us.get(spec.name, 0))
                     for spec in sorted(self.model.joints, key=lambda spec: spec.channel)]
        tracker = PulseTracker(start, channel, pulse, motion.frame_s, speed_us_s=speed, window=window)
        await motion.follow(tracker, "pulse", None, label, done)

    def hold_pulse(self: Engine, joint: str, pulse_us: int, speed_us_s: float | None = None,
                   window: tuple[int, int] = (PULSE_MIN_US, PULSE_MAX_US)) -> asyncio.Future[bool]:
        """Move ``joint``'s servo to ``pulse_us`` (raw, 500-2500 us, inside ``window``) slowly and hold it there.

        The other channels keep the pulses the board outputs. A call while such a move runs for the same
        joint moves its target (hold-to-repeat); one asked between two moves waits for the first to be
        confirmed. The future resolves once the board holds the pulse, False if stopped or refused.
        """
        done: asyncio.Future[bool] = asyncio.get_running_loop().create_future()
        label = f"{joint} to {pulse_us} us"
        dispatcher, motion = self.dispatcher, self.motion
        if joint not in JOINTS or self.model is None:
            return dispatcher._refuse(done, label, f"unknown joint {joint!r}", "keyboard")
        try:
            pulse = check_pulse(pulse_us)
        except CalibrationError as err:
            return dispatcher._refuse(done, label, str(err), "keyboard")
        refusal = motion.refusal()
        if refusal:
            return dispatcher._refuse(done, label, refusal, "keyboard")
        channel = self.model.joint(joint).channel
        tracker = motion.tracker
        if (self._pulse_wanted is None and motion.joining("pulse") and isinstance(tracker, PulseTracker)
                and tracker.channel == channel):
            tracker.retarget(pulse)
            motion.jog_waiters.append(done)
            return done
        waiters = [done]
        if self._pulse_wanted is not None:
            waiters = [*self._pulse_wanted[5], done]  # the earlier request is overtaken: it ends with this one
        speed = float(speed_us_s or RAW_SPEED_US_S)
        self._pulse_wanted = (channel, pulse, speed, window, label, waiters)
        if self._pulse_worker is None:
            self._pulse_worker = self.spawn(self._pulse_moves())
        return done

    def voice_paused(self: Engine, reason: str | None) -> None:
        """While ``reason`` is set, nothing heard is executed: voice intents are refused with it (stop words
        still stop). ``None`` lifts the pause."""
        self.state.voice_paused = reason or ""
        self.publisher.emit("listening", mode=self.state.listening, available=self.state.voice_available,
                            reason=self.state.voice_reason, paused=self.state.voice_paused)
        self.publisher.publish(now=True)

    async def board_limits(self: Engine, timeout: float = 2.0) -> list[tuple[int, int]] | None:
        """The board's pulse windows in force (by channel), or None when the board keeps none (SSC-32, no
        link, firmware before 1.2)."""
        link = self._links.link
        if link is None:
            return None
        try:
            reply = await link.read_limits(timeout=timeout)
        except Exception:  # noqa: BLE001 - no limits to read: NoBoardLimits, LimitsRefused (old firmware), timeout
            return None
        return [(int(lo), int(hi)) for lo, hi in reply.windows]

    async def store_board_limits(self: Engine, windows: Sequence[Sequence[int]],
                                 timeout: float = 3.0) -> list[tuple[int, int]]:
        """Store six (min, max) windows in the board's EEPROM; returns what the board then has in force.

        Raises UserError-like ``CalibrationError`` with the board's reason when it refuses (wider than its
        compiled bounds, a servo outside its new window) or there is no board that keeps limits.
        """
        link = self._links.link
        if link is None:
            raise CalibrationError("no board connected: its limits cannot be stored")
        try:
            reply = await link.write_limits([tuple(int(v) for v in w) for w in windows], timeout=timeout)
        except Exception as err:  # noqa: BLE001 - one sentence for the screen, whatever the cause
            raise CalibrationError(f"the board did not store the limits: {err}") from err
        stored = [(int(lo), int(hi)) for lo, hi in reply.windows]
        self.emit("board_limits", windows=[list(w) for w in stored], origin=int(getattr(reply, "origin", 0)))
        return stored

    def save_calibration(self: Engine, specs: Sequence[JointSpec], now: Any = None) -> dict[str, Any]:
        """Write the calibrated joints into the config file the console was started with (a backup first).

        Returns {"path", "backup"}; raises CalibrationError (nothing written) when the result would not pass
        ``armconsole config --check``.
        """
        from console.calibration_store import save_calibration

        target = self.config.source
        if target is None:
            from console.config import config_path

            target = config_path(None)
        result = save_calibration(Path(target), specs, now=now)
        self.emit("calibration_saved", path=str(result.path), backup=str(result.backup or ""),
                  joints=[spec.name for spec in specs])
        return {"path": result.path, "backup": result.backup}

    async def board_pulse(self: Engine, joint: str, timeout: float = 1.0) -> int | None:
        """The pulse the board outputs on ``joint``'s channel once its interpolation has ended (its STATUS
        says not moving), None without an answer. A confirmed position is one the servo stays at."""
        if self.model is None:
            return None
        channel = self.model.joint(joint).channel
        deadline = asyncio.get_running_loop().time() + timeout
        while True:
            status = await self._links.board_status(timeout=timeout)
            if status is None:
                return None
            pulses = list(status.pulses)
            if not getattr(status, "moving", False) or asyncio.get_running_loop().time() > deadline:
                return int(pulses[channel])
            await asyncio.sleep(0.02)  # one servo frame: the board's interpolation moves on per frame


def _heading(status: Any) -> list[int] | None:
    """The pulses (by channel) a board's STATUS says it is heading for: its targets where a channel is on."""
    if status is None:
        return None
    pulses = [int(p) for p in status.pulses]
    targets = getattr(status, "targets", None)
    if targets is None:
        return pulses
    return [int(t) if p else 0 for p, t in zip(pulses, targets)]
