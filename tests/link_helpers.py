"""A running ArmLink for tests, and waiting for what the board reports.

``running_link`` starts the link task, waits until the board answered, and closes everything afterwards.
``status_when`` asks the board for its status until it shows what the test waits for: the board's own
report, polled with a timeout that fails the test, instead of a fixed sleep before asking once.
``trace_shows`` waits for armsim's pulse trace to reach given pulses; ``frames_pass`` waits for a number of
the board's own 20 ms frames (how a test checks that the arm *stays* put).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable
from typing import Any

from console.engine.link_supervisor import SIM_STALL_MS
from console.link import protocol
from console.link.binary_session import MIN_IN_FLIGHT
from console.link.serial_link import ArmLink, LinkState
from tests.helpers import wait_until_async


@contextlib.asynccontextmanager
async def running_link(url: str, baud: int = 115200, up_timeout: float = 10.0,
                       up_states: tuple[LinkState, ...] = (LinkState.UP,), **options) -> AsyncIterator[ArmLink]:
    """``ArmLink(url, baud, **options)`` with its ``run()`` task, once the board has answered (the link is
    in one of ``up_states``: a faulty wire may make it DEGRADED from the start).

    The boards here share this machine's CPU, so the stall deadline is the engine's for the simulated arm
    (SIM_STALL_MS) unless a test sets ``stall_ms`` (0: the real board's automatic 100 ms).
    """
    options.setdefault("stall_ms", SIM_STALL_MS)
    link = ArmLink(url, baud, **options)
    task = asyncio.create_task(link.run())
    try:
        await link.wait_state(*up_states, timeout=up_timeout)
        yield link
    finally:
        await link.close()
        await task


def settled(status: Any) -> bool:
    """The board's interpolation has finished (works for the binary board's and the SSC-32's status)."""
    return not status.moving


async def status_when(link: ArmLink, condition: Callable[[Any], bool] = settled, timeout: float = 10.0,
                      what: str = "the board reported no motion") -> Any:
    """The first fresh status that satisfies ``condition``; a status request lost on a faulty wire is one
    more poll. Fails the test after ``timeout`` seconds, naming the last status seen."""
    last: list[Any] = []

    async def poll() -> Any:
        try:
            status = await link.request_status(timeout=1.0)
        except TimeoutError:
            return None
        last[:] = [status]
        return status if condition(status) else None

    return await wait_until_async(poll, timeout, lambda: f"{what}; last status {last[0] if last else None}",
                                  interval=0.02)


async def trace_shows(arm: Any, pulses: Any, timeout: float = 10.0) -> list[str]:
    """armsim's debug trace once its last line shows ``pulses`` (the firmware generates them now; its
    stderr reaches the file a little after the STATUS that reports them)."""
    await wait_until_async(lambda: arm.outputs(list(pulses)), timeout, f"armsim's trace shows {list(pulses)}")
    return arm.debug_lines()


async def frames_pass(link: ArmLink, frames: int, since: Any) -> Any:
    """The first status at least ``frames`` firmware frames (20 ms each) after the status ``since``: a test
    that checks the arm *stays* put waits on the board's own clock, not on the test's."""
    return await status_when(link, lambda s: (s.frame_count - since.frame_count) & 0xFFFF >= frames,
                             what=f"the board ran {frames} more frames")


SETPOINT_FRAME_BYTES = protocol.frame_size(protocol.SetTargets((1500,) * protocol.CHANNELS))


def unread_at_freeze_bytes(link: ArmLink) -> int:
    """The most a board can have left unread when it froze: the link's in-flight budget (binary_session:
    MIN_IN_FLIGHT frames always, else max_in_flight_ms of wire time, and the frame that crossed it)."""
    return max(MIN_IN_FLIGHT * SETPOINT_FRAME_BYTES, math.ceil(link.max_in_flight_s * link.baud / 10) + SETPOINT_FRAME_BYTES)


def unread_setpoints(link: ArmLink) -> int:
    """How many setpoint frames written before a stop the board may never apply: those it had not read
    (the in-flight budget), which the stop's flush of the port's output buffer throws away or which a
    simulated board, descheduled on a busy machine, reads together with the stop."""
    return math.ceil(unread_at_freeze_bytes(link) / SETPOINT_FRAME_BYTES)
