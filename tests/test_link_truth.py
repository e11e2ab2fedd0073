"""What the console calls done is what the board accepted and reports (issue 11, "truth from the board").

Two boards the real firmware cannot imitate, each a small pty fake (tests/fixtures/fake_board.py): one NAKs
every SET_TARGETS and keeps reporting 1500 us everywhere, one answers every frame with a SEQ it was never
sent. The console on top is the real one: ArmLink through pyserial, the engine, the headless runner.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from console.arm import servo
from console.engine import Engine
from console.headless import run_headless
from console.link import protocol
from console.link.serial_link import LinkState
from tests.fixtures.engine import Recorder, engine_config
from tests.fixtures.fake_board import HOLDING, FakeBoard, LosesTheLastSetpoint, refuse_motion, wrong_seq
from tests.helpers import wait_until_async
from tests.link_helpers import running_link

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def refusing_board():
    with FakeBoard(refuse_motion) as board:
        yield board


async def test_a_refused_motion_fails_with_the_boards_reason_and_the_pose_stays_where_the_board_is(
    refusing_board: FakeBoard, tmp_path: Path
) -> None:
    engine = Engine(engine_config(tmp_path), port=refusing_board.path, listen="off", interactive=False)
    recorder = Recorder()
    engine.subscribe(recorder)
    await engine.start()
    try:
        assert engine.link.state == LinkState.UP
        ok = await engine.execute("turn left twenty degrees")
        rejected = [e.data for e in recorder.of("rejected")]
        state = engine.state
        held = servo.pulses_to_joints(engine.model, list(HOLDING))
    finally:
        await engine.shutdown()
    assert ok is False
    assert any("refused the motion" in r["reason"] and "payload" in r["reason"].lower() for r in rejected), rejected
    assert state.pulses_us["base"] == HOLDING[engine.model.joint("base").channel], "the pose is the board's"
    assert state.joints[0] == pytest.approx(held[0], abs=0.5)


async def test_a_script_on_a_refusing_board_reports_the_failure_and_exits_non_zero(
    refusing_board: FakeBoard, tmp_path: Path
) -> None:
    script = tmp_path / "moves.txt"
    script.write_text("turn left twenty degrees\nopen the gripper\n")
    out = io.StringIO()
    status = await run_headless(engine_config(tmp_path), port=refusing_board.path, script=script, out=out,
                                keep_going=True)
    events = [json.loads(line) for line in out.getvalue().splitlines() if line.strip()]
    done = [e for e in events if e["type"] == "done"]
    assert status != 0
    assert [d["ok"] for d in done] == [False, False], done


async def test_answers_with_a_seq_never_sent_are_protocol_errors_and_never_bring_the_link_up() -> None:
    with FakeBoard(wrong_seq) as board:
        faults: list[dict] = []
        async with running_link(board.path, up_states=(LinkState.CONNECTING,),
                                on_event=lambda e: e.type == "fault" and faults.append(e.data)) as link:
            await wait_until_async(lambda: link.stats.protocol_errors >= 3, 10, "three answers to unknown SEQs")
            await wait_until_async(lambda: any(f["kind"] == "protocol" for f in faults), 5, "a protocol fault")
            assert link.state == LinkState.CONNECTING, "an answer to nothing we sent proves nothing"
            assert link.stats.rtt_last_ms is None and link.stats.frames_in >= 3
    assert "no frame was sent with it" in next(f["detail"] for f in faults if f["kind"] == "protocol")


async def test_an_engine_on_a_wrong_seq_board_refuses_to_move(tmp_path: Path) -> None:
    config = engine_config(tmp_path)
    config.link.connect_timeout_s = 0.5
    with FakeBoard(wrong_seq) as board:
        engine = Engine(config, port=board.path, listen="off", interactive=False)
        await engine.start()
        try:
            refusal = engine.motion_refusal()
            ok = await engine.execute("open the gripper")
            sent_motion = [f for f in board.received if isinstance(f.message, protocol.SetTargets)]
        finally:
            await engine.shutdown()
    assert refusal is not None and "connecting" in refusal
    assert ok is False
    assert not sent_motion, "nothing was told to move"


@pytest.mark.parametrize("lost_status_requests", [0, 2])
async def test_after_a_stop_the_link_believes_the_board_not_the_setpoint_it_last_wrote(lost_status_requests) -> None:
    """A stop flushes setpoints still in the OS buffer: the pose it holds is the board's, not the last one sent.
    A status request lost after the stop (or answered too late, on a busy machine) is asked again, heartbeats
    or not: until the board has said where it stopped, the link does not know."""
    with FakeBoard(LosesTheLastSetpoint(lost=1200, unanswered_after_stop=lost_status_requests)) as board:
        async with running_link(board.path) as link:
            link.heartbeats_paused = True
            await link.wait_idle()
            link.send_targets([1100] * 6, 0)
            await wait_until_async(lambda: link.wire_pulses == [1100] * 6 and not link.in_flight, 5, "1100 applied")
            link.send_targets([1200] * 6, 0)
            await wait_until_async(lambda: link.wire_pulses == [1200] * 6, 5, "1200 written")
            link.stop()
            await wait_until_async(lambda: link.wire_pulses == [1100] * 6, 5, "the board's pose adopted")
            assert link.last_status is not None and list(link.last_status.targets) == [1100] * 6
    assert [f.message.pulses[0] for f in board.received if isinstance(f.message, protocol.SetTargets)] == [1100, 1200]
