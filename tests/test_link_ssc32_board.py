"""ArmLink with board="ssc32" (no acks, moves confirmed by Q/QP polling) against the real armsim.

The firmware speaks the SSC-32 subset on the same port as its binary frames, so the simulated arm stands in
for a stock Lynxmotion SSC-32 here: the console sends only ASCII lines and reads only the raw query bytes.
"""

from __future__ import annotations

import asyncio
import re

import pytest

from console.link.serial_link import ArmLink, LinkEvent, LinkState, Ssc32Status
from tests.helpers import wait_until_async
from tests.link_helpers import running_link, status_when, trace_shows

pytestmark = pytest.mark.timeout(60)

A = [1000, 1200, 1400, 1600, 1800, 2000]
B = [1500, 1500, 1500, 1500, 1500, 1500]


def running(url: str, events: list[LinkEvent], **options):
    return running_link(url, board="ssc32", on_event=events.append, status_poll_ms=50, **options)


async def confirmed(events: list[LinkEvent], count: int, timeout: float = 10.0) -> list[int]:
    """The pulses of the ``count``-th confirmed move, once it was confirmed."""
    done = await wait_until_async(lambda: [e for e in events if e.type == "confirmed"][count - 1:], timeout,
                                  f"move {count} was confirmed")
    return done[0].data["pulses"]


async def test_moves_are_confirmed_by_polling(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    events: list[LinkEvent] = []
    async with running(arm.path, events) as link:
        assert re.fullmatch(r"ARMFW 1\.2\.0\+([0-9a-f]{8}|unknown)", link.version)
        link.send_targets(A, 300)
        assert await confirmed(events, 1) == A
        link.send_targets(B, 0)
        assert await confirmed(events, 2) == B
        assert isinstance(link.last_status, Ssc32Status) and list(link.last_status.pulses) == B
        stats = link.stats
        # No reply garbled. A poll answered after its deadline counts as a timeout and its answer as late: on
        # a CPU shared with the simulated arm (two busy processes beside it) that happened twice in a run, and
        # both moves were still confirmed above, which is what polling is for.
        assert stats.frames_out >= 4 and stats.frames_in >= 4 and stats.decode_errors == 0
        assert stats.timeouts < stats.frames_out
        assert stats.rtt_p50_ms is not None
    await trace_shows(arm, B)  # armsim's own trace agrees


async def test_stop_holds_mid_move_and_limp_turns_outputs_off(sim_arm_factory):
    arm = sim_arm_factory()
    events: list[LinkEvent] = []
    async with running(arm.path, events) as link:
        link.send_targets(A, 0)
        await confirmed(events, 1)
        link.send_targets(B, 2000)
        await status_when(link, lambda s: s.moving and mid_move(s.pulses), what="the move under way")
        link.stop()
        held = await status_when(link, lambda s: not s.moving)
        # The SSC-32 has no clock to read back (no frame counter): the arm must not move during a stretch of
        # time, so a fixed one it is (the 2 s move would change the pulses by about 75 us in it).
        await asyncio.sleep(0.3)
        later = await link.request_status()
        assert not later.moving and later.pulses == held.pulses, "the arm holds where it stopped"
        assert mid_move(held.pulses)
        link.limp()
        await status_when(link, lambda s: list(s.pulses) == [0] * 6)


def mid_move(pulses) -> bool:
    """Every channel that moves from A to B is strictly between the two."""
    return all(min(a, b) < p < max(a, b) for a, b, p in zip(A, B, pulses) if a != b)


async def test_a_board_that_never_answers_is_not_up(sim_arm_factory, tmp_path):
    # A pty with nobody behind it: the port opens, VER gets no answer, the link must not claim UP.
    import os
    import pty

    master, slave = pty.openpty()
    try:
        events: list[LinkEvent] = []
        link = ArmLink(os.ttyname(slave), 115200, board="ssc32", on_event=events.append, status_poll_ms=50)
        task = asyncio.create_task(link.run())
        await wait_until_async(lambda: link.stats.timeouts >= 1, 10, "VER timed out")
        assert link.state == LinkState.CONNECTING
        await link.close()
        await task
    finally:
        os.close(master)
        os.close(slave)


async def test_an_answer_after_its_timeout_is_dropped_and_the_next_one_lines_up():
    # The real armsim answers at once and cannot be told to answer late, so the test plays the board on a pty
    # here (its answers are the SSC-32's bytes; the firmware's own answers are tested above). The poll period
    # is long because it is also the quiet time after a timeout: the test has that long to answer late. A
    # second to answer in time, so that the answers the test does give in time count as such on a busy CPU.
    import os
    import pty

    master, slave = pty.openpty()
    heard = bytearray()
    loop = asyncio.get_running_loop()
    loop.add_reader(master, lambda: heard.extend(os.read(master, 1024)))
    link = ArmLink(os.ttyname(slave), 115200, board="ssc32", status_poll_ms=3000, ack_timeout_ms=1000)
    task = asyncio.create_task(link.run())
    try:
        await wait_until_async(lambda: b"VER\r" in heard, 10, "the link asked for the version")
        os.write(master, b"SSC32-TEST\r")
        await link.wait_state(LinkState.UP, timeout=10)
        await wait_until_async(lambda: heard.count(b"Q\r") == 1 and link.stats.timeouts == 1, 10,
                               "the first poll timed out")
        assert link.stats.late_replies == 0 and link.stats.frames_in == 1  # the version was in time
        os.write(master, b"+")  # "moving", too late to be trusted
        await wait_until_async(lambda: link.stats.late_replies == 1, 10, "the late answer was read")
        assert link.stats.decode_errors == 0, "a late answer is no garbage"
        assert link.last_status is None or not link.last_status.moving, "a late answer says nothing"
        await wait_until_async(lambda: heard.count(b"Q\r") == 2, 10, "the next poll, after the quiet time")
        os.write(master, b".")
        await wait_until_async(lambda: link.stats.frames_in == 2, 10, "the next answer was read")
        assert link.last_status is not None and not link.last_status.moving
        assert link.stats.late_replies == 1 and link.stats.decode_errors == 0 and link.stats.timeouts == 1
    finally:
        loop.remove_reader(master)
        await link.close()
        await task
        os.close(master)
        os.close(slave)


async def test_a_fast_stream_at_9600_coalesces_instead_of_queueing(sim_arm_factory):
    # A 6-servo group line is ~46 bytes: 48 ms at 9600 baud, so 50 Hz does not fit. The link must keep
    # only the newest setpoint rather than pile lines up in the OS buffer, and confirm the last one.
    arm = sim_arm_factory(baud=9600)
    events: list[LinkEvent] = []
    link = ArmLink(arm.path, 9600, board="ssc32", on_event=events.append, status_poll_ms=50)
    task = asyncio.create_task(link.run())
    try:
        await link.wait_state(LinkState.UP, timeout=5)
        last = A
        for i in range(30):
            last = [1000 + 10 * i + 100 * ch for ch in range(6)]
            link.send_targets(last, 0)
            await asyncio.sleep(0.02)  # paces the stimulus: a 50 Hz stream
        await wait_until_async(lambda: any(e.type == "confirmed" and e.data["pulses"] == last for e in events),
                               10, "the last setpoint was confirmed")
        assert link.stats.coalesced > 0
        written = len(link.setpoint_latency_ms)  # one entry per move line written
        assert written < 30 and written + link.stats.coalesced == 30
        assert not [e for e in events if e.type == "fault" and e.data["kind"] == "mismatch"]
    finally:
        await link.close()
        await task
