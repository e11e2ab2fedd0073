"""ArmLink.stream(): setpoints sent from the streamer thread, on the real simulated arm.

The arm is the firmware's C core behind a pty (firmware/build/armsim); what reached the servos is read from
its ``--debug`` trace and STATUS replies. The point of the streamer is that frame timing no longer needs the
event loop: the decoupling test blocks the loop on purpose (``time.sleep`` inside a coroutine, as a long
Textual render would) and checks from the streamer's own send timestamps that frames kept going out. The
bounds are generous on purpose (a shared, loaded machine): this is a behavioural test, not a benchmark.
"""

from __future__ import annotations

import asyncio
import os
import signal
import threading
import time

import numpy as np
import pytest

from console.arm import servo
from console.arm.model import ArmModel
from console.link.link_types import LinkState
from console.link import serial_link
from console.link.serial_link import ArmLink
from console.link.streamer import PlannedSetpoints, StreamHandle, start_stream
from tests.helpers import wait_until_async
from tests.link_helpers import frames_pass, running_link, status_when, trace_shows, unread_setpoints
from tests.test_execution_sim import by_joint, power_up_at_home, trace

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

MODEL = ArmModel.lynx6()
FRAME_S = 0.02
BASE = MODEL.joint("base").channel


def base_ramp(frames: int, step_us: int = 4) -> np.ndarray:
    """(frames, 6) pulses by channel: home, with the base moving ``step_us`` a frame."""
    home = np.array(servo.joints_to_pulses(MODEL, MODEL.home), dtype=int)
    rows = np.tile(home, (frames, 1))
    rows[:, BASE] += step_us * (np.arange(frames) + 1)
    return rows


def planned(pulses: np.ndarray, move_ms: int, times_s: np.ndarray | None = None) -> PlannedSetpoints:
    """Raw frames as a setpoint source: frame i at ``times_s[i]`` (default i frames)."""
    return PlannedSetpoints.from_pulses(pulses, FRAME_S, move_ms, times_s=times_s)


async def stopped_mid_stream(link: ArmLink, ramp: np.ndarray, after_frames: int) -> StreamHandle:
    """Stream ``ramp`` and stop the link once ``after_frames`` of it are sent: a stop in mid-motion."""
    handle = link.stream(planned(ramp, 40), FRAME_S)
    await wait_until_async(lambda: handle.frames_sent >= after_frames, 20, f"{after_frames} frames of the stream sent")
    link.stop()
    return handle


async def block_loop(seconds: float) -> tuple[float, float]:
    """Hold the event loop (no await) for ``seconds``, like a long render; returns (start, end)."""
    start = time.monotonic()
    time.sleep(seconds)
    return start, time.monotonic()


async def test_a_streamed_trajectory_arrives_frame_by_frame(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path) as link:
        skip = await power_up_at_home(link, arm)
        frames_out, acks, coalesced = link.stats.frames_out, link.stats.acks, link.stats.coalesced
        fallbacks = link.stats.stream_fallbacks
        writer = link.frame_writer  # the pty has a descriptor: streamed frames go through the writer process
        assert writer is not None and writer.alive
        writes = writer.writes
        ramp = base_ramp(50)
        seen: list[int] = []
        handle = link.stream(planned(ramp, 40), FRAME_S, on_frame=lambda frame: seen.append(frame.index))
        assert await handle.wait() is True, (handle.error, handle.frames_sent, handle.cancelled)
        assert handle.frames_sent == 50 and seen == list(range(50))  # every frame, in order, reported
        assert link.wire_pulses == list(ramp[-1]) and link.current_targets == list(ramp[-1])
        # On absolute deadlines: frame i never leaves before start + i frames.
        assert np.all(np.array(handle.send_times) - handle.start_at >= np.arange(50) * FRAME_S - 1e-4)
        await link.wait_idle()
        status = await status_when(link)
        assert list(status.pulses) == list(ramp[-1])
        # Framed, acknowledged frames like any other: one frame out per setpoint, each ACKed. Except where the
        # board was late to answer (a busy machine): then the frame is the loop's to write (a fallback), and
        # the next setpoint may replace it before it is written (latest wins, never a backlog). Load run F.2
        # saw 49 ACKs and one timeout; a run with the simulated board at a low priority, 2 fallbacks.
        replaced = link.stats.coalesced - coalesced
        assert replaced <= 5
        assert link.stats.frames_out - frames_out >= 50 - replaced
        assert link.stats.acks - acks >= 50 - replaced
        through_loop = link.stats.stream_fallbacks - fallbacks
        assert through_loop <= 5 and writer.writes - writes >= 50 - replaced - through_loop
        assert link.in_flight == 0
        frames, pulses = trace(await trace_shows(arm, status.pulses), skip)
    base = by_joint(pulses)[:, 0]
    assert len(base) >= 40  # the servo followed frame by frame, it did not jump to the end
    assert np.all(np.diff(base) >= 0) and base[-1] == ramp[-1, BASE]


async def test_stop_mid_stream_halts_within_one_frame(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        ramp = base_ramp(200, step_us=2)
        handle = await stopped_mid_stream(link, ramp, 30)
        sent_at_stop = handle.frames_sent
        stopped_at = time.monotonic()
        assert await handle.wait() is False
        assert handle.cancelled and handle.frames_sent == sent_at_stop  # nothing after stop() returned
        assert 10 < sent_at_stop < 100  # a stop in mid-stream
        assert handle.send_times[-1] <= stopped_at
        await link.wait_idle()
        held = await link.request_status()
        later = await frames_pass(link, 15, since=held)  # 300 ms of the board's clock
        assert not later.moving and later.pulses == held.pulses  # the arm holds still
        # It stopped where it was: at most the interpolation lead (two frames of 2 us) behind a frame it
        # applied, and never past the last one written. Which one it applied last is not known here: the last
        # few written may never have been read (unread_setpoints), as in test_execution_sim's stop test.
        written = [setpoint.pulses[BASE] for setpoint in handle.sent]
        recent = written[-(unread_setpoints(link) + 1):]
        assert recent[0] - (3 * 2 + 2) <= held.pulses[BASE] <= recent[-1], (held.pulses[BASE], recent)
        assert link.current_targets is None


@pytest.mark.timing  # frames sent during an 80 ms block, gaps between sends
async def test_a_blocked_event_loop_does_not_delay_the_frames(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running_link(arm.path) as link:
        skip = await power_up_at_home(link, arm)
        ramp = base_ramp(60)
        handle = link.stream(planned(ramp, 40), FRAME_S)
        await wait_until_async(lambda: handle.frames_sent >= 15, 20, "0.3 s of the stream sent")
        start, end = await block_loop(0.08)  # four frames with the loop frozen
        assert await handle.wait() is True
        sent = np.array(handle.send_times)
        during = sent[(sent > start) & (sent < end)]
        assert len(during) >= 2, f"only {len(during)} frames left while the loop was blocked for 80 ms"
        around = sent[(sent > start - 2 * FRAME_S) & (sent < end + 2 * FRAME_S)]
        assert np.max(np.diff(around)) < 3 * FRAME_S  # no gap of three frames while blocked for four
        assert handle.late_frames <= 2
        await link.wait_idle()
        status = await status_when(link)
        assert list(status.pulses) == list(ramp[-1])
        frames, pulses = trace(await trace_shows(arm, status.pulses), skip)
    assert np.all(np.diff(by_joint(pulses)[:, 0]) >= 0)  # the ACKs handled late upset nothing on the wire


async def test_a_new_command_cancels_the_stream(sim_arm_factory):
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        handle = link.stream(planned(base_ramp(100), 40), FRAME_S)
        await wait_until_async(lambda: handle.frames_sent >= 10, 20, "0.2 s of the stream sent")
        home = servo.joints_to_pulses(MODEL, MODEL.home)
        link.send_targets(home, 200)  # e.g. a jog key: it overrides the planned motion
        sent = handle.frames_sent
        assert await handle.wait() is False and handle.frames_sent == sent
        await link.wait_idle()
        assert list((await status_when(link)).pulses) == home


async def test_a_streamer_thread_that_wakes_after_the_stop_writes_nothing(sim_arm_factory):
    """``cancel()`` waits only 20 ms for the streamer thread, and a thread descheduled for longer between its
    last check of the cancel flag and its write (a busy machine can do that) calls the link's send after the
    stop is on the wire, as here (played from a thread of the test's: the descheduling itself cannot be
    arranged). Before the link checked the cancel under its write lock, this frame moved the arm."""
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        ramp = base_ramp(200, step_us=2)
        handle = await stopped_mid_stream(link, ramp, 10)
        await link.wait_idle()
        held = await frames_pass(link, 3, since=await link.request_status())
        wire = link.wire_pulses
        away = tuple(int(p) for p in ramp[-1])  # far from where the stop held the arm
        assert await asyncio.to_thread(link._stream_send, handle, away, 40, time.monotonic()) is None
        later = await frames_pass(link, 10, since=held)
        assert later.pulses == held.pulses and later.targets == held.targets  # the arm did not move
        assert link.wire_pulses == wire  # no SET_TARGETS went out
        assert link.current_targets is None  # and a reconnect would restate the stop, not this frame


async def test_a_report_that_reaches_the_loop_after_the_cancel_says_so():
    """The engine's picture ignores the pose of such a report (a stop's read-back is newer). The wire here is
    a list: what is under test is the streamer's own bookkeeping."""
    sent: list[tuple[int, ...]] = []
    seen = []
    three_sent = threading.Event()

    def send(handle, pulses, move_ms, at) -> float:
        sent.append(pulses)
        if len(sent) == 3:
            three_sent.set()
        return time.monotonic()

    handle = start_stream(send, planned(base_ramp(50), 40), FRAME_S, on_frame=seen.append)
    # The loop is held (a long render): frames go out, their reports wait in the loop's queue.
    assert three_sent.wait(10), "the streamer sent three frames"
    handle.cancel()  # waits for the third frame's send to finish: it is counted in frames_sent
    assert await handle.wait() is False
    assert len(seen) == handle.frames_sent >= 3 and len(sent) == handle.frames_sent
    assert all(frame.stream_cancelled for frame in seen)
    calm = start_stream(send, planned(base_ramp(3), 40), FRAME_S, on_frame=seen.append)
    assert await calm.wait() is True
    assert [frame.stream_cancelled for frame in seen[-3:]] == [False] * 3  # reported while it ran


def test_stream_refuses_frames_it_cannot_send():
    link = ArmLink("loop://", 115200)  # never run: the frames are checked before any thread starts
    with pytest.raises(ValueError, match="6 channels"):
        link.stream(planned(np.zeros((5, 4), dtype=int), 40), FRAME_S)
    with pytest.raises(ValueError, match="0..65535"):
        planned(np.full((5, 6), 70000), 40)
    with pytest.raises(ValueError, match="non-decreasing"):
        planned(np.full((3, 6), 1500), 40, times_s=np.array([0.0, 0.04, 0.02]))


async def test_streamed_frames_survive_random_faults_with_the_usual_retries(sim_arm_factory, tmp_path):
    """The fault relay (tests/fixtures/faultproxy.py) between the link and armsim drops, corrupts, duplicates and
    delays frames both ways while the streamer thread writes: its frames are retried under the same rules
    as the loop's (the arm ends at the last frame, every channel only ever moves up: nothing reordered)."""
    from tests.fixtures.faultproxy import TO_BOARD, TO_HOST, FaultProxy
    from tests.test_link_faults import quiet_status, running

    arm = sim_arm_factory(debug=True)
    proxy = FaultProxy(arm.path, tmp_path / "ttyPROXY", seed=4321)
    try:
        # The relay's delays (80 ms, compounding when two come close) are not the stalls this test is about
        # (tests/test_link_stall.py has those): a stall deadline above them.
        async with running(str(proxy.link_path), stall_ms=1000) as link:
            start = [1000, 1100, 1200, 1300, 1400, 1500]
            link.send_targets(start, 0)
            await link.wait_idle()
            await trace_shows(arm, start)
            proxy.set_rates(TO_BOARD, drop=0.04, corrupt=0.04, duplicate=0.04, delay=0.03)
            proxy.set_rates(TO_HOST, drop=0.04, corrupt=0.04, duplicate=0.04, delay=0.03)
            ramp = np.array(start) + 4 * np.arange(1, 151)[:, None]
            handle = link.stream(planned(ramp, 0), FRAME_S)
            assert await handle.wait() is True
            status = await quiet_status(link, proxy)
            stats = link.stats
        assert list(status.pulses) == list(ramp[-1])
        assert proxy.total_injected() >= 20 and stats.retries + stats.superseded > 0
        lines = [pulses for _, pulses in arm.pulse_trace()]
        moved = np.array(lines[lines.index(start):], dtype=int)
        assert np.all(np.diff(moved, axis=0) >= 0), "a frame was applied out of order or twice"
    finally:
        proxy.close()


async def test_a_frame_writer_that_dies_loses_the_session_not_the_arm(sim_arm_factory):
    """The writer process is killed mid-stream (the OOM killer, a stray signal): a frame it may not have
    written is a lost port, like a write that failed. The link reconnects with a writer of its own, says
    again what the arm was last told, and streams through the new writer."""
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        first = link.frame_writer
        assert first is not None and first.alive
        handle = link.stream(planned(base_ramp(150), 40), FRAME_S)
        await wait_until_async(lambda: handle.frames_sent >= 10, 20, "10 frames of the stream sent")
        first._proc.kill()
        await link.wait_state(LinkState.DISCONNECTED, LinkState.CONNECTING, timeout=5)
        await link.wait_state(LinkState.UP, timeout=10)
        second = link.frame_writer
        assert second is not None and second is not first and second.alive and not first.alive
        handle.cancel()
        writes = second.writes
        ramp = base_ramp(20)
        again = link.stream(planned(ramp, 40), FRAME_S)
        assert await again.wait() is True
        assert second.writes - writes >= 15  # through the new writer (latest wins may merge a few)
        await link.wait_idle()
        assert list((await status_when(link)).pulses) == list(ramp[-1])


async def test_frames_a_silent_board_has_no_room_for_are_left_to_the_loop_and_counted(sim_arm_factory):
    """The board stops answering mid-stream (frozen here): once its answers are overdue the streamer thread
    does not write on into the silence; each frame goes to the loop's latest-wins setpoint instead, and
    ``stream_fallbacks`` counts it (what the frame-by-frame test allows for on a busy machine)."""
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        before = link.stats.stream_fallbacks
        handle = link.stream(planned(base_ramp(150), 40), FRAME_S)
        await wait_until_async(lambda: handle.frames_sent >= 5, 20, "the stream under way")
        os.kill(arm.process.pid, signal.SIGSTOP)
        try:
            await wait_until_async(lambda: link.stats.stream_fallbacks > before, 10, "a frame left to the loop")
        finally:
            os.kill(arm.process.pid, signal.SIGCONT)
        handle.cancel()
        await handle.wait()


async def test_a_stop_drops_the_frame_waiting_in_the_writer(sim_arm_factory, monkeypatch):
    """A frame handed to the writer waits there for its deadline (10 ms; 0.5 s here, so the test can stop in
    that window every time). A stop then drops it: the stop is not held up behind it, the frame is taken
    back out of the frames awaiting an ACK (no retry, no timeout for a frame that never left), and the
    firmware never applies it."""
    monkeypatch.setattr(serial_link, "WRITE_LEAD_S", 0.5)
    arm = sim_arm_factory()
    async with running_link(arm.path) as link:
        await power_up_at_home(link, arm)
        writer = link.frame_writer
        retries, timeouts = link.stats.retries, link.stats.timeouts
        ramp = base_ramp(40, step_us=10)
        handle = link.stream(planned(ramp, 40), FRAME_S)
        await wait_until_async(lambda: writer._pending, 10, "the first frame waiting in the writer")
        asked = time.monotonic()
        link.stop()
        assert await handle.wait() is False and handle.frames_sent == 0
        await link.wait_idle()
        assert writer.dropped == 1 and link.in_flight == 0
        assert link.stats.stop_written_at is not None and link.stats.stop_written_at >= asked
        home = servo.joints_to_pulses(MODEL, MODEL.home)
        status = await status_when(link)
        assert list(status.pulses) == home and list(status.targets) == home  # the frame never applied
        assert (link.stats.retries, link.stats.timeouts) == (retries, timeouts)
