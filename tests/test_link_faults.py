"""Faults on the wire: dropped, corrupted, delayed and duplicated frames between ArmLink and the real armsim.

A relay (tests/fixtures/faultproxy.py) sits on a pty pair between the console and the simulated arm and breaks
frames on purpose. For every fault we check three things: it was detected and counted (by the console's
stats or by the firmware's own counters in STATUS), the arm ends at exactly the commanded pulses, and no frame
was applied twice (the firmware's pulse trace never restarts a move or goes back to an older target).

No test sleeps before it asserts: each waits for what it expects (the firmware's trace showing a pose, the
scripted fault having hit its frame, a fault event, the board's frame counter) with a timeout that fails.
A status round trip is the barrier that makes "everything settled" exact: the proxy keeps the order of
frames in each direction, so once the board answers a status asked after the link went idle, every frame
sent before it (retries and delayed copies included) has been handled and every answer to them read.
"""

from __future__ import annotations

import asyncio

import pytest

from console.link import protocol
from console.link.serial_link import ArmLink, LinkState
from tests.fixtures.faultproxy import TO_BOARD, TO_HOST, FaultProxy
from tests.helpers import wait_until_async
from tests.link_helpers import frames_pass, running_link, status_when, trace_shows

pytestmark = pytest.mark.timeout(90)

A = [1000, 1100, 1200, 1300, 1400, 1500]
B = [1800, 1900, 2000, 1700, 1600, 1550]


@pytest.fixture
def proxied(sim_arm_factory, tmp_path):
    """(armsim with its pulse trace, a fault proxy in front of it, the path the console opens)."""
    arm = sim_arm_factory(debug=True)
    proxy = FaultProxy(arm.path, tmp_path / "ttyPROXY", seed=1234)
    yield arm, proxy, str(proxy.link_path)
    proxy.close()


def running(url: str, **options):
    return running_link(url, up_states=(LinkState.UP, LinkState.DEGRADED), **options)


def move_span(arm, start: list[int], goal: list[int]) -> int:
    """Frames in which the outputs changed on the way from ``start`` to ``goal``.

    A 400 ms move changes the outputs in each of its 20 frames; a move applied a second time part-way
    restarts its interpolation and takes more frames.
    """
    lines = [p for _, p in arm.pulse_trace()]
    last_start = max(i for i, p in enumerate(lines) if p == start)
    first_goal = next(i for i in range(last_start, len(lines)) if lines[i] == goal)
    return first_goal - last_start


async def quiet_status(link: ArmLink, proxy: FaultProxy) -> protocol.Status:
    """Stop injecting, let the link drain, then the board's status once it stopped moving (the barrier in
    the module docstring: nothing sent before it is still on its way)."""
    proxy.clear()
    await link.wait_idle(timeout=10)
    return await status_when(link, what="a quiet status from the board")


async def test_random_faults_both_ways_are_all_detected_and_the_arm_ends_where_commanded(proxied):
    arm, proxy, url = proxied
    async with running(url, stall_ms=1000) as link:  # the relay's compounding delays are not stalls here
        link.send_targets(A, 0)
        await link.wait_idle()
        await trace_shows(arm, A)
        proxy.set_rates(TO_BOARD, drop=0.04, corrupt=0.04, duplicate=0.04, delay=0.03)
        proxy.set_rates(TO_HOST, drop=0.04, corrupt=0.04, duplicate=0.04, delay=0.03)
        last = A
        for i in range(1, 151):  # a 50 Hz stream of distinct, increasing setpoints
            last = [p + 4 * i for p in A]
            link.send_targets(last, 0)
            await asyncio.sleep(0.02)  # paces the stimulus (a 50 Hz stream), nothing is asserted after it
        status = await quiet_status(link, proxy)
        stats = link.stats

    assert list(status.pulses) == last, "the arm ends at exactly the last commanded pulses"
    injected = proxy.injected
    assert proxy.total_injected() >= 20, f"the proxy should have broken plenty of frames: {injected}"

    # Every fault left a trace somewhere: the board's counters (corrupt frames it received), the
    # console's timeouts (lost or late frames), late ACKs (duplicates), CRC/decode errors (corrupt replies).
    board_errors = status.crc_errors + status.other_errors
    assert board_errors >= injected[TO_BOARD]["corrupt"]
    assert stats.crc_errors + stats.decode_errors + stats.timeouts >= injected[TO_HOST]["corrupt"]
    assert stats.late_acks + stats.timeouts >= injected[TO_BOARD]["duplicate"] + injected[TO_HOST]["duplicate"]
    detected = board_errors + stats.timeouts + stats.late_acks + stats.crc_errors + stats.decode_errors
    assert detected >= proxy.total_injected()
    assert stats.retries > 0

    # Nothing applied twice or out of order: every channel only ever moved up, through the stream.
    lines = [p for _, p in arm.pulse_trace()]
    start = lines.index(A)
    for before, after in zip(lines[start:], lines[start + 1 :]):
        assert all(b >= a for a, b in zip(before, after)), f"an older target was applied after {before}: {after}"


# Scripted single faults. Heartbeats and status polls are paused (and the watchdog off) so that the one
# frame the script aims at is the one it hits.
ACK = lambda f: isinstance(f.message, protocol.Ack)  # noqa: E731
TARGETS = lambda f: isinstance(f.message, protocol.SetTargets)  # noqa: E731
STATUS = lambda f: isinstance(f.message, protocol.Status)  # noqa: E731


@pytest.mark.parametrize(
    ("direction", "kind", "match"),
    [
        (TO_BOARD, "drop", TARGETS),
        (TO_BOARD, "corrupt", TARGETS),
        (TO_BOARD, "duplicate", TARGETS),
        (TO_BOARD, "delay", TARGETS),
        (TO_HOST, "drop", ACK),
        (TO_HOST, "corrupt", ACK),
        (TO_HOST, "duplicate", ACK),
        (TO_HOST, "delay", ACK),
        (TO_BOARD, "grow", TARGETS),
        (TO_HOST, "grow", ACK),
    ],
)
async def test_a_single_fault_on_a_timed_move_is_counted_and_never_applies_it_twice(proxied, direction, kind, match):
    arm, proxy, url = proxied
    # A grown or delayed ACK can hide every answer for about 100 ms on a loaded machine: that is the stall
    # deadline, and a stall is not what this tests (tests/test_link_stall.py): a deadline above it.
    async with running(url, watchdog_ms=0, stall_ms=1000) as link:
        link.heartbeats_paused = True
        # A clean move first: how many frames a 400 ms move takes on this firmware.
        link.send_targets(A, 0)
        await link.wait_idle()
        await trace_shows(arm, A)
        link.send_targets(B, 400)
        await link.wait_idle()
        await trace_shows(arm, B)
        clean_span = move_span(arm, A, B)
        link.send_targets(A, 0)
        await link.wait_idle()
        await trace_shows(arm, A)
        board_before = await status_when(link)  # the barrier: nothing of the clean moves is still on its way
        before = link.stats.to_dict()

        proxy.script(direction, kind, match)
        link.send_targets(B, 400)
        await wait_until_async(lambda: proxy.scripts_pending() == 0, 10, "the scripted fault hit its frame")
        status = await quiet_status(link, proxy)
        after = link.stats.to_dict()

    delta = {k: after[k] - before[k] for k in ("timeouts", "retries", "late_acks", "naks", "crc_errors", "decode_errors")}
    board_delta = (status.crc_errors - board_before.crc_errors) + (status.other_errors - board_before.other_errors)
    assert list(status.pulses) == B
    assert move_span(arm, A, B) == clean_span, "the move was applied once: it took exactly as long as a clean one"

    if kind in ("drop", "delay"):
        assert delta["timeouts"] >= 1 and delta["retries"] >= 1
    if kind == "delay" or kind == "duplicate":
        assert delta["late_acks"] >= 1, "the extra copy was answered and recognised as a duplicate"
    if kind == "corrupt" and direction == TO_BOARD:
        assert board_delta >= 1, "the firmware counted the corrupt frame"
        assert delta["naks"] + delta["timeouts"] >= 1 and delta["retries"] >= 1
    if kind == "grow" and direction == TO_BOARD:
        assert board_delta >= 1, "the firmware gave up on the frame and counted it"
        assert delta["retries"] >= 1
    if kind == "grow" and direction == TO_HOST:
        assert delta["decode_errors"] + delta["crc_errors"] >= 1, "the console gave up on the frame and counted it"
        assert delta["retries"] >= 1
    if kind == "corrupt" and direction == TO_HOST:
        assert delta["crc_errors"] + delta["decode_errors"] + delta["timeouts"] >= 1
        assert delta["retries"] >= 1


async def test_a_corrupted_status_reply_is_dropped_and_counted(proxied):
    arm, proxy, url = proxied
    async with running(url, watchdog_ms=0) as link:
        link.heartbeats_paused = True
        link.send_targets(A, 0)
        await link.wait_idle()
        await status_when(link, lambda s: list(s.pulses) == A)  # the barrier: the ACK's traffic is over
        crc_before = link.stats.crc_errors
        statuses: list[protocol.Status] = []
        link.subscribe(lambda e: statuses.append(e.data["status"]) if e.type == "status" else None)
        proxy.script(TO_HOST, "corrupt", STATUS)
        with pytest.raises(TimeoutError):
            await link.request_status(timeout=0.5)  # that status was corrupted: never delivered
        assert statuses == []
        assert link.stats.crc_errors + link.stats.decode_errors > crc_before or link.stats.noise_bytes > 0
        good = await link.request_status(timeout=1.0)
        assert list(good.pulses) == A


async def test_a_stop_asked_while_the_port_is_gone_is_sent_first_when_it_returns(proxied):
    arm, proxy, url = proxied
    async with running(url, watchdog_ms=0) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        await trace_shows(arm, A)
        link.send_targets(B, 3000)  # slow move; the arm keeps running while the console's port is gone
        await link.wait_idle()
        proxy.unplug()
        await link.wait_state(LinkState.DISCONNECTED, timeout=3)
        link.stop()
        await asyncio.sleep(0.3)  # paces the stimulus: the cable stays out a while (reopen attempts fail)
        proxy.replug()
        await link.wait_state(LinkState.UP, LinkState.DEGRADED, timeout=5)
        await link.wait_idle()
        first = await link.request_status()
        held = await frames_pass(link, 15, since=first)  # 300 ms of the board's own clock
    assert not held.moving and list(held.pulses) == list(first.pulses), "the stop reached the board"
    assert all(min(a, b) < p < max(a, b) for a, b, p in zip(A, B, held.pulses)), "it stopped mid-move"


async def test_a_board_that_goes_silent_is_a_stall_that_stops_the_motion_and_resumes_from_status(proxied):
    """Every answer lost (the board looks dead): within the stall deadline the link stops streaming, tells the
    arm to hold (the STOP, resent until answered) and says so; once answers flow again it reports the resume and
    the board holds where the STOP caught it. The move is never resent after the stall, so it is not finished."""
    arm, proxy, url = proxied
    states: list[str] = []
    faults: list[str] = []

    def listen(event) -> None:
        if event.type == "state":
            states.append(event.data["state"])
        elif event.type == "fault":
            faults.append(event.data["kind"])

    # stall_ms 0: the automatic deadline (100 ms), well inside the 2 s move (so that a loop late by a few
    # hundred ms on a busy machine still finds the move under way when it stops it)
    async with running(url, watchdog_ms=0, stall_ms=0, on_event=listen) as link:
        link.heartbeats_paused = True
        link.send_targets(A, 0)
        await link.wait_idle()
        await trace_shows(arm, A)
        proxy.set_rates(TO_HOST, drop=1.0)  # every answer lost for a while
        link.send_targets(B, 2000)
        await wait_until_async(lambda: "stall" in faults, 10, "the link reported the stall")
        assert link.state == LinkState.DEGRADED and link.stalled
        assert link.current_targets is None, "the move was replaced by a stop"
        await wait_until_async(lambda: link.stats.retries > link.retries, 10, "the STOP resent while unanswered")
        proxy.clear()
        await wait_until_async(lambda: "resumed" in faults, 10, "the link reported the resume")
        assert not link.stalled
        stalls = link.stats.stalls  # read before the check below, which runs on the real board's deadline
        status = await quiet_status(link, proxy)
    assert stalls == 1, "one blackout is one stall, however many frames went unanswered in it"
    assert not status.moving
    assert all(min(a, b) <= p <= max(a, b) for a, b, p in zip(A, B, status.pulses)), "held on the way"
    assert list(status.pulses) != B, "the STOP caught the move: it is not finished after the stall"
