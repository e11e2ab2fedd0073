"""A running ArmLink for tests, and waiting for what the board reports.

``running_link`` starts the link task, waits until the board answered, and closes everything afterwards.
``status_when`` asks the board for its status until it shows what the test waits for: the board's own
report, polled with a timeout that fails the test, instead of a fixed sleep before asking once.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

from console.link.serial_link import ArmLink, LinkState
from tests.helpers import wait_until_async


@contextlib.asynccontextmanager
async def running_link(url: str, baud: int = 115200, up_timeout: float = 10.0,
                       up_states: tuple[LinkState, ...] = (LinkState.UP,), **options) -> AsyncIterator[ArmLink]:
    """``ArmLink(url, baud, **options)`` with its ``run()`` task, once the board has answered (the link is
    in one of ``up_states``: a faulty wire may make it DEGRADED from the start)."""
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
