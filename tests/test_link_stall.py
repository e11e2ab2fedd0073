"""A stalled link (issue 11, defect 1): the board falls silent mid-move, the console stops, and on resume
nothing from before the stall moves the arm.

The stall is real: the simulated arm (the firmware's C core behind a pty) is frozen with SIGSTOP in the middle
of "turn left eighty degrees" and thawed with SIGCONT, at 115200 and at 9600 baud. The console's writes go
through a wire tap (tests/fixtures/protocol_tap.py) that records every frame and every output flush, on the
real pty; what reached the servos is armsim's own pulse trace. A pty hands written bytes to the other side
at once (a frozen armsim finds them all when it wakes; an output flush recalls nothing), so the console's
defence is to stop feeding a board whose answers are late, then to stop it.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from console.engine import Engine
from console.link import protocol
from console.link.streamer import PlannedSetpoints
from tests.fixtures.engine import Recorder, engine_config
from tests.fixtures.protocol_tap import WireTap
from tests.helpers import wait_until, wait_until_async
from tests.link_helpers import running_link, unread_at_freeze_bytes
from tests.test_link_integrity import base_steps

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

# How long the board stays frozen: the test's input, not a wait for an event. It must exceed 1 s, after which
# armsim's clock resynchronises instead of catching up on the frames it missed (a shorter stall measures the
# catch-up, not the console). The run used 3 s.
STALL_S = 1.5
FRAME_S = 0.02  # armsim's servo frame (the firmware's 50 Hz tick)


def frozen(pid: int) -> bool:
    """The process is stopped by a signal (state T in /proc): it reads and prints nothing more."""
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().rsplit(")", 1)[1].split()[0] in ("T", "t")


def fault_of(kind: str):
    return lambda e: e.type == "link_fault" and e.data.get("kind") == kind


@pytest.mark.parametrize("baud", [115200, 9600])
async def test_a_stall_mid_move_stops_the_arm_and_nothing_from_before_it_moves_the_arm_after(
    baud: int, sim_arm_factory, tmp_path: Path
) -> None:
    arm = sim_arm_factory(baud=baud, debug=True)
    tap = WireTap(arm.path)
    config = engine_config(tmp_path)
    config.link.port, config.link.baud = tap.url, baud
    engine = Engine(config, listen="off", interactive=False)
    recorder = Recorder()
    engine.subscribe(recorder)
    await engine.start()
    try:
        slew = engine.link.slew_us_per_frame[engine.model.joint("base").channel]
        unread = unread_at_freeze_bytes(engine.link)
        start = engine.state.pulses_us["base"]
        engine.set_speed(20)
        lines_before = len(arm.debug_lines())
        command = asyncio.ensure_future(engine.execute("turn left eighty degrees"))
        channel = engine.model.joint("base").channel

        def base_moved() -> bool:
            trace = arm.pulse_trace()
            return bool(trace) and abs(trace[-1][1][channel] - start) >= 100

        await wait_until_async(base_moved, 30, "the base 100 us into the move")

        os.kill(arm.process.pid, signal.SIGSTOP)
        wait_until(lambda: frozen(arm.process.pid), 5, "armsim frozen")
        frozen_at = len(tap.frames)
        await recorder.wait_for(fault_of("stall"), 10)
        stalled_at = len(tap.frames)
        engine.emergency_stop("keyboard")  # pressed during the stall
        await asyncio.sleep(STALL_S)  # the stall goes on (stimulus only: nothing is asserted after it)
        trace_at_thaw = arm.debug_lines()
        written_at_thaw = len(tap.frames)
        flushes = list(tap.flushes)
        os.kill(arm.process.pid, signal.SIGCONT)

        await recorder.wait_for(fault_of("resumed"), 10)
        ok = await asyncio.wait_for(command, 10)
        status = await engine.link.request_status()
        await wait_until_async(lambda: engine.state.pulses_us["base"] == status.pulses[0] or None, 5,
                               "the state re-read from the board")
        held = await engine.link.request_status()
        trace = arm.debug_lines()
        rejected = [e.data["reason"] for e in recorder.of("rejected")]
        broken = engine.link.stats.decode_errors + engine.link.stats.crc_errors
    finally:
        await engine.shutdown()
        tap.close()

    assert ok is False and any("stalled" in r for r in rejected), rejected
    # A board frozen mid-reply finishes the reply when it wakes: a pause is no broken frame (a UART sends a
    # frame's bytes back to back; armsim releases each reply in one piece, firmware/host/armsim.c).
    assert broken == 0, f"{broken} broken frame(s) counted from a board that only paused"
    # During the stall only STOPs were written, each after an output flush: what the board finds when it
    # wakes starts with a STOP, and no frame written before the stall is written again after it.
    during = tap.frames[stalled_at:written_at_thaw]
    assert during and all(isinstance(w.message, protocol.Stop) for w in during), during
    last_flush = max(f for f in flushes if f <= written_at_thaw)
    assert last_flush >= stalled_at and isinstance(tap.frames[last_flush].message, protocol.Stop)
    into_silence = {w.seq for w in tap.frames[frozen_at:stalled_at] if isinstance(w.message, protocol.SetTargets)}
    assert len(into_silence) <= 3, f"{len(into_silence)} setpoints fed to the frozen board before the stall"
    before_stall = {w.seq for w in tap.frames[:stalled_at] if isinstance(w.message, protocol.SetTargets)}
    after = [w for w in tap.frames[stalled_at:] if isinstance(w.message, protocol.SetTargets)]
    assert not after, f"setpoints written after the stall: {after[:3]} (seqs before it: {sorted(before_stall)[:5]}...)"
    # The servos: never faster than the slew limit. After the thaw armsim runs the tick its frozen clock owed,
    # then takes the bytes still ahead of the first STOP at the baud rate while its 20 ms ticks go on
    # interpolating, and the STOP holds them. So the base moves on for at most 1 + that wire time's worth of
    # ticks, by less than one frame at the top speed in all, then holds where the STOP caught it.
    steps = base_steps(engine, trace[lines_before:], start)
    assert steps.max() <= slew, f"a frame moved the base {steps.max()} us (limit {slew})"
    moved_after = base_steps(engine, trace[len(trace_at_thaw) - 1:], 0)[1:] if len(trace) > len(trace_at_thaw) else np.zeros(0)
    ahead = unread + sum(protocol.frame_size(w.message) for w in tap.frames[frozen_at:stalled_at + 1])
    ticks = 1 + math.ceil(ahead * 10 / baud / FRAME_S)
    assert len(moved_after) <= ticks and moved_after.sum() <= slew, \
        f"moved after the thaw: {moved_after} us (at most {ticks} frames: {ahead} bytes ahead of the STOP)"
    assert not held.moving and held.pulses == status.pulses
    assert engine.state.pulses_us["base"] == held.pulses[0]


@pytest.mark.timing
async def test_the_stall_is_reported_within_its_deadline(sim_arm_factory) -> None:
    """Wall clock: from the freeze to the stall fault takes the stall deadline (three 50 Hz frames plus the
    ACK timeout) plus the wire time ahead and one link-thread tick; allow 150 ms of scheduling on top."""
    arm = sim_arm_factory(baud=115200)
    faults: list[tuple[str, float]] = []
    frames = np.repeat(np.arange(1500, 1700, 2)[:, None], 6, axis=1)
    async with running_link(arm.path, stall_ms=0, on_event=lambda e: e.type == "fault" and faults.append(
            (e.data["kind"], time.monotonic()))) as link:  # 0: the automatic deadline a real board gets
        handle = link.stream(PlannedSetpoints.from_pulses(frames, 0.02, 40), 0.02)
        await wait_until_async(lambda: handle.frames_sent >= 10, 10, "the stream under way")
        os.kill(arm.process.pid, signal.SIGSTOP)
        frozen_at = time.monotonic()
        await wait_until_async(lambda: any(k == "stall" for k, _ in faults), 10, "the stall fault")
        deadline = link.stall_s
        os.kill(arm.process.pid, signal.SIGCONT)
    took = next(t for k, t in faults if k == "stall") - frozen_at
    assert took <= deadline + 0.15, f"stall reported {took * 1000:.0f} ms after the freeze (deadline {deadline * 1000:.0f} ms)"
