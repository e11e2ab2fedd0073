"""The engine's one picture of the arm (console/engine/reporting.py): what the board said wins over a frame
report that lagged behind it.

Found in a load run: a held jog key stopped, the engine read the board back (15.96 degrees, where the
firmware's interpolation was when the stop arrived), and then the report of the stream's last frame, written
before the stop but handed to the loop late by a descheduled streamer thread, set the state to that frame's
16.0 degrees. Here the late report is handed to the publisher directly, as the thread's callback would
deliver it; no other part is stood in for.
"""

from __future__ import annotations

from console.arm import servo
from console.arm.model import ArmModel
from console.engine.reporting import StatePublisher
from console.events import EventBus
from console.link.streamer import SentFrame, Setpoint
from console.state import ArmState


HELD = [15.96, 90.0, -90.0, 0.0, 0.0, 30.0]  # where the board said it holds, asked at t = 100 s


def publisher_after_read_back() -> tuple[StatePublisher, list]:
    """A publisher (and the events it published) that showed the board's answer to a question at 100 s."""
    bus = EventBus()
    events: list = []
    bus.subscribe(events.append)
    out = StatePublisher(ArmState(), bus)
    out.model = ArmModel.lynx6()
    out.show_board_pose(HELD, servo.joints_to_pulses(out.model, HELD), asked_at=100.0)
    return out, events


def frame_at(model: ArmModel, joints: list[float], sent_at: float) -> SentFrame:
    pulses = tuple(servo.joints_to_pulses(model, joints))
    return SentFrame(7, Setpoint(pulses, 20, tuple(joints)), sent_at, sent_at)


def test_a_frame_written_before_the_board_was_asked_does_not_move_the_picture() -> None:
    out, events = publisher_after_read_back()
    model = out.model
    late = [16.0, 90.0, -90.0, 0.0, 0.0, 30.0]
    out.frame(frame_at(model, late, sent_at=99.99))  # written before the read-back, reported after it
    assert out.state.joints == tuple(HELD)
    assert out.state.pulses_us == dict(servo.pulses_by_joint(model, servo.joints_to_pulses(model, HELD)))
    # the frame was on the wire all the same: its event carries what was written
    frames = [e for e in events if e.type == "frame"]
    assert frames and frames[-1].data["pulses_us"] == dict(servo.pulses_by_joint(model, servo.joints_to_pulses(model, late)))


def test_a_frame_written_after_the_read_back_shows_as_usual() -> None:
    out, _ = publisher_after_read_back()
    moving = [17.5, 90.0, -90.0, 0.0, 0.0, 30.0]
    out.frame(frame_at(out.model, moving, sent_at=100.02))  # the next motion's first frame
    assert out.state.joints == tuple(moving)
