"""The arm's link as the engine sees it: connect (starting the simulated arm), watch, report, close.

Why its own piece: everything about the wire that is not motion lives here: which port, the simulated
arm's process, waiting for the board to answer, sampling the link's state and statistics into
``ArmState.link``, turning the link's thread callbacks into loop calls, and closing safely (stop, limp if
asked, let those frames reach the wire, then close). The engine decides what a lost link means for the
motion in progress (``on_lost``); this module only notices it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from typing import Any

from console.config import Config
from console.link.port_lock import PortInUse
from console.link.serial_link import ArmLink, LinkEvent
from console.link.virtual import SimArm, start_sim
from console.state import ArmState

log = logging.getLogger(__name__)

__all__ = ["LINK_EVENT_PERIOD_S", "LINK_POLL_PERIOD_S", "LinkSupervisor"]

LINK_POLL_PERIOD_S = 0.25  # how often link state/stats are sampled
LINK_EVENT_PERIOD_S = 1.0  # `link` events: at once on a state change, else stats once a second
#: At most this long, at close, for the board to acknowledge the stop (and limp) and run a servo frame on it.
CLOSE_WAIT_S = 1.0
#: The stall deadline for the simulated arm when ``[link] stall_ms`` is 0 (auto). The simulated board shares
#: this machine's CPU: on a loaded machine it can miss 100 ms (the real board's auto deadline at 50 Hz)
#: without anything being wrong with a wire, and a false stall stops the motion.
SIM_STALL_MS = 500

Emit = Callable[..., Any]


class LinkSupervisor:
    """Owns the ArmLink, its task and the simulated arm; keeps ``state.link`` current.

    ``shared_sim`` is the pty of a simulated arm another process runs: opening it counts as simulated.
    ``emit(type, **data)`` publishes events, ``fail(message)`` reports errors, ``on_lost()`` is called when
    a link that was up goes down, ``on_motion_fault(reason)`` when the board cannot be carrying out the
    motion (it stalled, or refused a motion frame), ``on_resumed()`` when a stalled board answers again.
    """

    def __init__(self, config: Config, state: ArmState, *, emit: Emit, fail: Callable[[str], None],
                 on_lost: Callable[[], None], on_motion_fault: Callable[[str], None] = lambda reason: None,
                 on_resumed: Callable[[], None] = lambda: None, sim_options: dict[str, Any] | None = None,
                 shared_sim: str | None = None) -> None:
        self._config = config
        self._state = state
        self._emit = emit
        self._fail = fail
        self._on_lost = on_lost
        self._on_motion_fault = on_motion_fault
        self._on_resumed = on_resumed
        self._sim_options = dict(sim_options or {})
        self._shared_sim = shared_sim  # the pty of a simulated arm another process runs (Engine's sim_port)
        self._loop: asyncio.AbstractEventLoop | None = None
        self.link: ArmLink | None = None
        self.sim_arm: SimArm | None = None
        self._task: asyncio.Task[Any] | None = None
        self._last_state: str | None = None
        self._last_event_t = 0.0

    @property
    def state_name(self) -> str:
        """"disconnected", "connecting", "up" or "degraded"."""
        return self.link.state.value if self.link is not None else "disconnected"

    @property
    def up(self) -> bool:
        return self.state_name in ("up", "degraded")

    @property
    def stalled(self) -> bool:
        """The board stopped answering with frames unanswered: nothing moves until it answers."""
        return self.link is not None and self.link.stalled

    async def open(self, url: str | None, simulate: bool, slew_us_per_frame: Any = None) -> bool:
        """Connect to ``url``, or start and connect the simulated arm when it is None and ``simulate``.

        True when the link runs (up, or retrying by itself); False when it could not be opened at all,
        with the reason as an `error`.
        """
        self._loop = asyncio.get_running_loop()
        if self.link is not None:
            await self.close(limp=False)
        simulated = url is None or (self._shared_sim is not None and url == self._shared_sim)
        if url is None:
            url = await self._start_sim(simulate)
            if url is None:
                return False
        try:
            overrides: dict[str, Any] = {"slew_us_per_frame": slew_us_per_frame}
            if simulated and self._config.link.stall_ms == 0:
                overrides["stall_ms"] = SIM_STALL_MS
            self.link = ArmLink.from_config(self._config.link, url=url, on_event=self._on_link_event, **overrides)
        except Exception as err:  # noqa: BLE001 - a UserError naming the port, or worse: tell the operator
            self._fail(f"cannot open the link to {url}: {err}")
            await self._close_sim()
            return False
        info = self._state.link
        info.port, info.baud, info.board, info.simulated = url, self.link.baud, self.link.board, simulated
        self._task = asyncio.create_task(self.link.run(), name="engine-link")
        await self._wait_up(self._config.link.connect_timeout_s)
        if self._task.done():  # the port could not be opened at all (the reason is an `error` event)
            await self.close(limp=False)
            self.poll(force=True)
            return False
        self.poll(force=True)
        return True

    async def _start_sim(self, simulate: bool) -> str | None:
        if not simulate:
            self._fail("no serial port configured: pass --port PORT or use the simulated arm (--sim)")
            return None
        try:
            self.sim_arm = await asyncio.to_thread(start_sim, None, self._config.link.baud, **self._sim_options)
        except Exception as err:  # noqa: BLE001 - UserError or a missing build: tell the operator
            self._fail(f"cannot start the simulated arm: {err}")
            return None
        return str(self.sim_arm.path)

    async def _wait_up(self, timeout_s: float) -> None:
        assert self._task is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self.up and not self._task.done():
            await asyncio.sleep(0.02)
        if self._task.done() and not self._task.cancelled() and self._task.exception() is not None:
            err = self._task.exception()
            # Another console owns the arm: its sentence names the port and the owner, and is what a second
            # browser tab must be able to read whole in a narrow log.
            self._fail(str(err) if isinstance(err, PortInUse) else f"link to {self._state.link.port} failed: {err}")

    async def close(self, *, limp: bool) -> None:
        """Hold (and limp if asked), wait until the board has applied that, close the port and the sim."""
        link, task = self.link, self._task
        if link is not None:
            with contextlib.suppress(Exception):
                link.stop()
            if limp:
                with contextlib.suppress(Exception):
                    link.limp()
            await _let_the_board_apply(link)
            with contextlib.suppress(Exception):
                await link.close()
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self.link, self._task = None, None
        await self._close_sim()
        self._state.link.state = "disconnected"

    async def _close_sim(self) -> None:
        if self.sim_arm is not None:
            sim, self.sim_arm = self.sim_arm, None
            with contextlib.suppress(Exception):
                await asyncio.to_thread(sim.stop)

    async def board_pulses(self, timeout: float = 1.0) -> list[int] | None:
        """The pulses the board says it outputs (by channel), or None when it does not answer."""
        status = await self.board_status(timeout)
        return list(status.pulses) if status is not None else None

    async def board_status(self, timeout: float = 1.0) -> Any:
        """A fresh STATUS (or SSC-32 status) asked now, or None when the board does not answer."""
        if self.link is None:
            return None
        try:
            return await self.link.request_status(timeout=timeout)
        except Exception:  # noqa: BLE001 - no answer is an answer: "unknown"
            return None

    async def settled_wire(self) -> list[int] | None:
        """Wait for the link to write what it was asked, then the pulses last written (by channel).

        The link coalesces setpoints (latest wins), so once it is idle the last one handed over is the
        last one written; reading ``wire_pulses`` makes the engine's final `state` exact regardless.
        """
        if self.link is None:
            return None
        with contextlib.suppress(Exception):  # a timeout: show what was written so far
            await self.link.wait_idle(timeout=0.5)
        return list(self.link.wire_pulses) if self.link.wire_pulses else None

    # ------------------------------------------------------------------ watching

    def _on_link_event(self, event: LinkEvent) -> None:
        """ArmLink's callback, on its thread: faults are logged, every event resamples on the loop."""
        if self._loop is None or self._loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):
            if event.type == "fault":
                self._loop.call_soon_threadsafe(self._on_fault, dict(event.data))
            elif event.type == "stall":
                reason = f"the link stalled ({event.data.get('reason')}): the arm was told to hold"
                self._loop.call_soon_threadsafe(self._on_motion_fault, reason)
            elif event.type == "refused" and event.data.get("motion"):
                reason = f"the board refused the motion ({event.data.get('reason')})"
                self._loop.call_soon_threadsafe(self._on_motion_fault, reason)
            elif event.type == "resumed":
                self._loop.call_soon_threadsafe(self._on_resumed)
            self._loop.call_soon_threadsafe(self.poll)

    def _on_fault(self, data: dict[str, Any]) -> None:
        """A wire fault (timeout, NAK, CRC): worth a line in the log, not an `error` (the link retries)."""
        message = f"link {data.get('kind', 'fault')}: {data.get('detail', '')}".strip()
        self._state.errors.append({"t": time.monotonic(), "message": message})
        self._emit("link_fault", **{k: str(v) for k, v in data.items()})

    async def monitor(self) -> None:
        """Sample the link every LINK_POLL_PERIOD_S for as long as the engine runs."""
        while True:
            await asyncio.sleep(LINK_POLL_PERIOD_S)
            try:
                self.poll()
            except Exception:  # noqa: BLE001 - the monitor must outlive one bad sample
                log.exception("link poll failed")

    def poll(self, force: bool = False) -> None:
        """Copy the link's state and stats into ``state.link``; a `link` event on a change or each second."""
        info = self._state.link
        was_up = info.up
        info.state = self.state_name
        stats = self.link.stats.to_dict() if self.link is not None else {}
        info.stats = stats
        history = stats.get("rtt_history_ms")
        if isinstance(history, list):
            info.rtt_ms.clear()
            info.rtt_ms.extend(float(v) for v in history[-info.rtt_ms.maxlen :] if v is not None)
        status = self.link.last_status if self.link is not None else None
        info.last_status = status.to_json() if status is not None else None
        now = time.monotonic()
        if force or info.state != self._last_state or now - self._last_event_t >= LINK_EVENT_PERIOD_S:
            self._last_state, self._last_event_t = info.state, now
            self._emit("link", state=info.state, stats=stats, port=info.port, board=info.board)
        if was_up and not info.up:
            self._on_lost()


async def _let_the_board_apply(link: ArmLink) -> None:
    """Wait until the board acknowledged the stop (and limp) and ran a servo frame since, so its outputs hold
    (or are off) before the port closes; bounded by CLOSE_WAIT_S. The board applies a frame at its next 20 ms
    servo frame, not when it acknowledges it: a simulated arm ended right after the ACK never would. A board
    that does not answer is left to its watchdog; the SSC-32 answers nothing, so its lines only go out."""
    deadline = time.monotonic() + CLOSE_WAIT_S
    with contextlib.suppress(Exception):  # a timeout, or the link lost meanwhile: close all the same
        await link.wait_idle(timeout=CLOSE_WAIT_S)
        if not link.up or link.board != "binary":
            return
        first = await link.request_status(timeout=max(0.0, deadline - time.monotonic()))
        while time.monotonic() < deadline:
            status = await link.request_status(timeout=max(0.0, deadline - time.monotonic()))
            if (status.frame_count - first.frame_count) & 0xFFFF >= 1:
                return
