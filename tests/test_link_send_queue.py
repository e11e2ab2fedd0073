"""What the link records as the arm's last command (console/link/send_queue.py): what a reconnect says again.

A streamed frame is stamped when the streamer thread asks for it but recorded only when it is known to go
out. A streamer thread descheduled across a stop records its frame after the stop was asked: the stop is
the newer request by stamp and must stay the record, or a reconnect would restate the frame and move an arm
that was told to hold. Pure bookkeeping, no port: the threads' interleaving is written out in order.
"""

from __future__ import annotations

from console.link.link_types import LinkStats
from console.link.send_queue import STOP, SendQueue

FRAME = (1600, 1500, 1500, 1500, 1500, 1500)


def test_a_frame_recorded_after_a_later_stop_does_not_replace_the_stop() -> None:
    queue = SendQueue(LinkStats())
    frame = queue.streamed(FRAME, 40)  # the streamer thread stamps its frame...
    queue.ask_stop()  # ...the loop's stop comes...
    queue.record(frame)  # ...and the thread, awake again, writes the frame (ahead of the stop on the wire)
    assert queue.last_motion == STOP and queue.current_targets is None
    assert queue.take_urgent() == STOP
    queue.restate()  # after a reconnect
    assert queue.take_urgent() == STOP and queue.take_setpoint() is None


def test_a_streamed_frame_is_the_record_once_it_goes_out() -> None:
    queue = SendQueue(LinkStats())
    queue.ask_stop()
    assert queue.take_urgent() == STOP
    frame = queue.streamed(FRAME, 40)
    assert queue.last_motion == STOP  # asked, not yet known to go out
    queue.record(frame)
    assert queue.last_motion == "targets" and queue.current_targets == list(FRAME)
    queue.record(queue.streamed((1500,) * 6, 40))  # the next frame
    queue.record(frame)  # an older one recorded late changes nothing
    assert queue.current_targets == [1500] * 6
    queue.restate()
    assert queue.take_setpoint().pulses == (1500,) * 6
