"""A running ArmLink for tests: the task started, the link up, and everything closed afterwards."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from console.link.serial_link import ArmLink, LinkState


@contextlib.asynccontextmanager
async def running_link(url: str, baud: int = 115200, up_timeout: float = 10.0, **options) -> AsyncIterator[ArmLink]:
    """``ArmLink(url, baud, **options)`` with its ``run()`` task, once the board has answered."""
    link = ArmLink(url, baud, **options)
    task = asyncio.create_task(link.run())
    try:
        await link.wait_state(LinkState.UP, timeout=up_timeout)
        yield link
    finally:
        await link.close()
        await task
