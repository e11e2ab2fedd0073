"""Host writes are ordered: the console never writes an older SET_TARGETS after a newer one.

Two threads write to the port: the loop's writer thread (frames the loop chose, and retries) and the streamer
thread (a planned motion). Each test below forces the interleaving that used to reorder frames, instead of
waiting for a loaded machine to produce it: ``ArmLink.writer_hook`` holds the writer thread at the one moment
another thread's frame may pass (after the loop decided to write, before the frame takes the write lock),
until the tap on the port (``tests/fixtures/protocol_tap.py``) has seen the streamer write a newer frame.
The same tap loses chosen frames (a frame the wire dropped) to provoke a retry or a fallback.

What is checked is the wire itself, decoded from the port's writes, and what the real firmware applied
(armsim's ``--debug`` trace): the ramps only ever go up, so any older frame after a newer one shows. (The
trace only lists outputs that lasted a servo frame; the hook waits for the newer frame to show there before
it lets the held one go, so a reordered frame could not hide within one servo frame.)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import numpy as np
import pytest

from console.link import protocol
from console.link.link_types import LinkStats
from console.link.streamer import PlannedSetpoints
from tests.fixtures.protocol_tap import WireTap
from tests.link_helpers import running_link, trace_shows

pytestmark = [pytest.mark.timeout(60), pytest.mark.slow]

START = [1000, 1100, 1200, 1300, 1400, 1500]
STEP_US = 8
STREAMER = "armlink-stream"
HOLD_S = 5.0  # longest the hook holds the writer waiting for the streamer (a failure, not a pause)


def ramp(frames: int) -> np.ndarray:
    """(frames, 6): every channel STEP_US higher each frame, so the ramp index is readable from any channel."""
    return np.array(START) + STEP_US * np.arange(1, frames + 1)[:, None]


def index_of(pulses: Sequence[int]) -> int:
    """Which ramp frame these pulses are (0-based); -1 for START, other values for other setpoints."""
    return (int(pulses[0]) - START[0]) // STEP_US - 1


class HoldUntilOvertaken:
    """A ``writer_hook``: the first time the writer thread is about to write a frame ``kind`` matching
    ``which``, hold it there until the streamer thread has written a later ramp frame and the firmware's
    outputs show it (so a frame written after it would last a servo frame and show in the trace too)."""

    def __init__(self, tap: WireTap, arm, kind: str, which: int, hold_s: float = HOLD_S) -> None:
        self.tap, self.arm, self.kind, self.which, self.hold_s = tap, arm, kind, which, hold_s
        self.forced = threading.Event()  # the streamer's newer frame went out while this one was held
        self.timed_out = False
        self._armed = True

    def __call__(self, kind: str, message: protocol.Message) -> None:
        if not (self._armed and kind == self.kind and isinstance(message, protocol.SetTargets)
                and index_of(message.pulses) == self.which):
            return
        self._armed = False
        deadline = time.monotonic() + self.hold_s
        newer = self.tap.wait_for(lambda w: w.thread == STREAMER and not w.lost
                                  and isinstance(w.message, protocol.SetTargets) and index_of(w.message.pulses) > self.which,
                                  self.hold_s)
        while newer and not self._firmware_shows_newer():
            if time.monotonic() > deadline:
                newer = False
            time.sleep(0.005)  # polling armsim's trace file, in the held writer thread
        if newer:
            self.forced.set()
        else:
            self.timed_out = True

    def _firmware_shows_newer(self) -> bool:
        lines = self.arm.debug_lines()
        return bool(lines) and index_of(lines[-1].split("pulses=")[1].split(",")) > self.which


async def up_at_start(link, arm) -> None:
    """The arm at START, in its outputs too (the trace starts there), and a quiet wire."""
    link.heartbeats_paused = True  # nothing but the test's frames on the wire (the watchdog is off)
    link.send_targets(START, 0)
    await link.wait_idle()
    status = await link.request_status()
    assert list(status.pulses) == START
    lines = await trace_shows(arm, START)
    assert lines and lines[-1].endswith("pulses=" + ",".join(map(str, START))), lines[-3:]


def wire_order(tap: WireTap) -> list[int]:
    """Ramp index of every SET_TARGETS that reached the board, in wire order, from START on."""
    indices = [index_of(w.message.pulses) for w in tap.targets()]
    return indices[indices.index(-1):]


def applied(arm) -> np.ndarray:
    """The pulses the firmware generated, from START on (armsim's debug trace, one line per change)."""
    lines = [[int(v) for v in line.split("pulses=")[1].split(",")] for line in arm.debug_lines()]
    return np.array(lines[lines.index(START):], dtype=int)


async def finished(link, arm, last: list[int]) -> np.ndarray:
    await link.wait_idle()
    status = await link.request_status()
    assert list(status.pulses) == last
    await trace_shows(arm, last)
    return applied(arm)


def lose_frame(tap: WireTap, index: int) -> None:
    """The wire drops the first write of ramp frame ``index``."""
    tap.lose(lambda f: isinstance(f.message, protocol.SetTargets) and index_of(f.message.pulses) == index)


def assert_in_order(hook: HoldUntilOvertaken, tap: WireTap, trace: np.ndarray) -> None:
    """The interleaving was forced, neither the wire nor the servos ever went back, and the held frame (older
    than the one that passed it) never reached the wire."""
    assert hook.forced.is_set() and not hook.timed_out, "the streamer's newer frame did not pass the held one"
    order = wire_order(tap)
    later = [(a, b) for a, b in zip(order, order[1:]) if b < a]
    assert not later, f"an older SET_TARGETS went out after a newer one: {later} in {order}"
    assert np.all(np.diff(trace, axis=0) >= 0), "the firmware applied an older frame after a newer one"
    assert hook.which not in order, f"the held frame {hook.which} went out after a newer one: {order}"


@pytest.fixture
def tapped_arm(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    tap = WireTap(arm.path)
    yield arm, tap
    tap.close()


async def test_the_stream_never_overtakes_a_retry(tapped_arm):
    """Frame 2 is lost; its retry is decided while it is still the newest frame, then held in the writer
    thread for 0.6 s, past frames 3 and 4's due times. Written after a newer frame, the retry would be applied
    last. The streamer does not get past it: while an answer is overdue it writes nothing (its frames wait in
    the queue, latest wins), so no streamed frame reaches the wire before the retry, and the ramp only rises.
    (Were one to get there anyway, the retry's own re-check in the write's critical section would drop it.)"""
    arm, tap = tapped_arm
    frames = ramp(5)
    # The hook holds the retry on purpose for longer than the stall deadline, which is not what this tests.
    async with running_link(tap.url, watchdog_ms=0, stall_ms=5000) as link:
        await up_at_start(link, arm)
        hook = HoldUntilOvertaken(tap, arm, "resend", which=2, hold_s=0.6)
        link.writer_hook = hook
        lose_frame(tap, 2)
        retries = link.stats.retries
        # 40 ms ACK timeout: frame 2's retry is decided ~150 ms before frame 3 is due.
        handle = link.stream(PlannedSetpoints.from_pulses(frames, 0.2, 0), 0.2)
        assert await handle.wait() is True
        trace = await finished(link, arm, list(frames[-1]))
    assert hook.timed_out and not hook.forced.is_set(), "a streamed frame passed the held retry"
    order = wire_order(tap)
    assert order == sorted(order) and order[-1] == len(frames) - 1, order
    assert np.all(np.diff(trace, axis=0) >= 0), "the firmware applied an older frame after a newer one"
    assert link.stats.retries > retries


async def test_a_fallback_frame_is_dropped_when_the_stream_already_sent_a_later_one(tapped_arm):
    """Window of one frame: frame 1 is lost, so frame 2 finds the window full and falls back to the loop.
    When frame 1's retry is answered the loop takes frame 2, and the hook holds it until the streamer has
    written frame 3 directly. Frame 2 must then be dropped, not written after frame 3."""
    arm, tap = tapped_arm
    frames = ramp(5)
    times = np.array([0.0, 0.2, 0.21, 1.5, 1.7])  # frame 3 long after frame 1's retry has been answered
    async with running_link(tap.url, watchdog_ms=0, window=1, stall_ms=5000) as link:  # held on purpose
        await up_at_start(link, arm)
        hook = HoldUntilOvertaken(tap, arm, "send", which=2)
        link.writer_hook = hook
        lose_frame(tap, 1)
        coalesced = link.stats.coalesced
        handle = link.stream(PlannedSetpoints.from_pulses(frames, 0.2, 0, times_s=times), 0.2)
        assert await handle.wait() is True
        trace = await finished(link, arm, list(frames[-1]))
    assert_in_order(hook, tap, trace)
    assert link.stats.coalesced > coalesced


async def test_a_setpoint_the_loop_took_is_dropped_when_a_newer_stream_wrote_first(tapped_arm):
    """send_targets(A), then a stream: the loop has taken A off the queue, and the hook holds its write until
    the streamer has written the stream's first frame. A was asked first, so it must not follow."""
    arm, tap = tapped_arm
    frames = ramp(3)
    older = [900] * 6  # below every ramp frame: index_of gives a negative number below START's -1
    async with running_link(tap.url, watchdog_ms=0) as link:
        await up_at_start(link, arm)
        hook = HoldUntilOvertaken(tap, arm, "send", which=index_of(older))
        link.writer_hook = hook
        link.send_targets(older, 0)
        handle = link.stream(PlannedSetpoints.from_pulses(frames, 0.05, 0), 0.05, start_at=time.monotonic() + 0.02)
        assert await handle.wait() is True
        trace = await finished(link, arm, list(frames[-1]))
    assert_in_order(hook, tap, trace)
    assert wire_order(tap)[:2] == [-1, 0]  # START, then straight to the stream


def test_rtt_percentiles_match_the_nearest_rank_ones_within_a_sample():
    """statistics.quantiles interpolates where the old nearest-rank code picked a sample: the result lies
    between the samples next to the old pick, and equals it where they agree (rounded as published)."""
    rng = np.random.default_rng(7)
    for n in (2, 3, 10, 59, 500):
        stats = LinkStats()
        for ms in rng.gamma(2.0, 1.5, size=n):
            stats.record_rtt(float(ms))
        ordered = sorted(stats.rtt_samples)
        for q in (0.5, 0.95):
            old = min(len(ordered) - 1, int(q * len(ordered)))
            low, high = ordered[max(0, old - 1)], ordered[min(len(ordered) - 1, old + 1)]
            assert low <= stats.rtt_percentile(q) <= high, (n, q)
    steady = LinkStats()
    for ms in [2.5] * 40 + [9.0] * 2:
        steady.record_rtt(ms)
    assert steady.to_dict()["rtt_p50_ms"] == 2.5 and steady.to_dict()["rtt_p95_ms"] == 2.5
    single = LinkStats()
    assert single.rtt_p50_ms is None
    single.record_rtt(3.0)
    assert single.rtt_p50_ms == 3.0 == single.rtt_p95_ms
