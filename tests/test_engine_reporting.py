"""The engine's one picture of the arm (console/engine/reporting.py): what the board said after a stop wins
over a frame report that lags behind it.

The streamer reports each frame to the loop after writing it; a report delayed on a busy machine can reach
the loop after the stop's read-back of the board, and must not then move the state back to the frame's
angles. (An earlier version of this file blamed such a report for a load-run failure of the held-jog test;
that was a misreading: the 16.0 degrees there was the read-back, quantized to the pulse, arriving after the
test had read the frame's exact 15.96. The test's wait is fixed in tests/fixtures/engine.py.) The rule is
the stream's cancellation, which the streamer marks on a report when it reaches the loop
(tests/test_link_streamer.py), not a timestamp: a descheduled thread stamps its frame late too. Here the
reports are handed to the publisher directly, as the streamer delivers them; no other part is stood in for.
"""

from __future__ import annotations

from console.arm import servo
from console.arm.model import ArmModel
from console.engine.reporting import StatePublisher
from console.events import EventBus
from console.link.streamer import SentFrame, Setpoint
from console.state import ArmState


HELD = [15.96, 90.0, -90.0, 0.0, 0.0, 30.0]  # where the board said it holds after the stop


def publisher_after_read_back() -> tuple[StatePublisher, list]:
    """A publisher (and the events it published) that showed the board's answer after a stop."""
    bus = EventBus()
    events: list = []
    bus.subscribe(events.append)
    out = StatePublisher(ArmState(), bus)
    out.model = ArmModel.lynx6()
    out.show_pose(HELD, servo.joints_to_pulses(out.model, HELD))
    return out, events


def report(model: ArmModel, joints: list[float], stream_cancelled: bool) -> SentFrame:
    pulses = tuple(servo.joints_to_pulses(model, joints))
    return SentFrame(7, Setpoint(pulses, 20, tuple(joints)), 99.99, 99.99, stream_cancelled)


def test_a_report_that_came_after_its_stream_was_cancelled_does_not_move_the_picture() -> None:
    out, events = publisher_after_read_back()
    model = out.model
    late = [16.0, 90.0, -90.0, 0.0, 0.0, 30.0]
    out.frame(report(model, late, stream_cancelled=True))
    assert out.state.joints == tuple(HELD)
    assert out.state.pulses_us == dict(servo.pulses_by_joint(model, servo.joints_to_pulses(model, HELD)))
    # the frame was on the wire all the same: its event carries what was written
    frames = [e for e in events if e.type == "frame"]
    assert frames and frames[-1].data["pulses_us"] == dict(servo.pulses_by_joint(model, servo.joints_to_pulses(model, late)))


def test_a_report_of_a_running_stream_shows_as_usual() -> None:
    out, _ = publisher_after_read_back()
    moving = [17.5, 90.0, -90.0, 0.0, 0.0, 30.0]
    out.frame(report(out.model, moving, stream_cancelled=False))  # the next motion's first frame
    assert out.state.joints == tuple(moving)
