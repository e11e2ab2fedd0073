"""What the engine tells the world: events, refusals, errors, spoken replies and the one ArmState.

Why its own piece: every part of the engine reports (the dispatcher refuses a command, the motion owner shows
a frame, the link supervisor a fault), and they must all report the same way: a ``rejected`` event with the
reason (and the reason spoken, where replies are on), an ``error`` event that is also kept in
``state.errors``, and `state` events coalesced to 10 Hz while the arm moves at 50 frames a second.

The state's pose is only ever set from what was sent or what the board reported (``show_pose``), with the
exact joint angles the pulses came from: nothing here turns pulses back into angles. What the board reported
after a stop wins over a frame report that lagged behind it: the streamer reports each frame after writing
it, and on a busy machine a report can reach the loop after the stop's read-back. Such a report says its
stream was cancelled (``SentFrame.stream_cancelled``), and only its event is published.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Sequence
from typing import Any

from console.arm import kinematics, servo
from console.arm.model import ArmModel
from console.events import Event, EventBus
from console.link.streamer import SentFrame
from console.state import ArmState, TipState

#: `state` events are coalesced to this period during motion (frames go out at 50 Hz).
STATE_EVENT_PERIOD_S = 0.1


class StatePublisher:
    """Owns the event bus and publishes the ArmState; ``model`` is set once the engine has built it."""

    def __init__(self, state: ArmState, bus: EventBus) -> None:
        self.state = state
        self.bus = bus
        self.model: ArmModel | None = None
        self.speaker: Any = None  # console.voice.speech_out.Speaker, when spoken replies are on
        self.loop: asyncio.AbstractEventLoop | None = None
        self._state_flush: asyncio.TimerHandle | None = None

    # ------------------------------------------------------------------ events

    def emit(self, type_: str, **data: Any) -> Event:
        event = Event(type_, time.monotonic(), data)
        self.bus.publish(event)
        return event

    def reject(self, text: str, reason: str, source: str) -> None:
        """A command that will not be carried out: the event, the state's last rejection, the spoken reason."""
        self.state.last_rejection = {"text": text, "reason": reason, "source": source}
        self.note_outcome(text, source, f"did not act on it: {reason}", final=True)
        self.emit("rejected", text=text, reason=reason, source=source)
        self.say(reason)

    def heard(self, text: str, confidence: float) -> None:
        """A final utterance: the latest one moves back (the one "what did you hear" asks about)."""
        self.state.earlier_final = self.state.last_final
        self.state.last_final = {"text": text, "confidence": confidence, "outcome": None}

    def note_outcome(self, text: str, source: str, outcome: str, *, final: bool = False) -> None:
        """What became of the latest final (understood, then perhaps refused): kept for "what did you hear"."""
        heard = self.state.last_final
        if source == "voice" and heard is not None and heard["text"] == text and (final or not heard["outcome"]):
            heard["outcome"] = outcome

    def reply(self, text: str, topic: str, **details: Any) -> None:
        """An answer in words: the panel's reply line, a ``reply`` event, and speech where replies are on."""
        self.state.last_reply = {"text": text, "topic": topic}
        self.emit("reply", text=text, topic=topic, **details)
        self.say(text)

    def fail(self, message: str) -> None:
        """Something the operator must know went wrong (kept in ``state.errors`` for the event log)."""
        self.state.errors.append({"t": time.monotonic(), "message": message})
        self.emit("error", message=message)

    def say(self, text: str) -> None:
        if self.speaker is not None:
            with contextlib.suppress(Exception):
                self.speaker.say(text)

    # ------------------------------------------------------------------ the pose

    def show_pose(self, joints: Sequence[float], pulses_by_channel: Sequence[int] | None = None) -> None:
        """Set the state's joints (and the pulses that carry them, by channel) with the fingertip and drawing.

        Without pulses, the pulses shown so far stay; before the first frame they are what ``joints`` would
        put on the wire (shown, not yet sent).
        """
        assert self.model is not None
        state = self.state
        state.joints = tuple(float(v) for v in joints)
        if pulses_by_channel is not None:
            state.pulses_us = {k: int(v) for k, v in servo.pulses_by_joint(self.model, list(pulses_by_channel)).items()}
        elif not state.pulses_us:
            by_channel = servo.joints_to_pulses(self.model, list(state.joints))
            state.pulses_us = dict(servo.pulses_by_joint(self.model, by_channel))
        q = list(state.joints)
        tip = kinematics.forward(self.model, q)
        state.points = tuple(kinematics.points(self.model, q).as_list())
        state.tip = TipState(float(tip.x), float(tip.y), float(tip.z), float(tip.pitch), float(tip.roll))

    def show_pulses(self, pulses_by_channel: Sequence[int]) -> None:
        """The pulses last written, by channel (after a motion: what the wire carried last)."""
        assert self.model is not None
        self.state.pulses_us = {k: int(v) for k, v in servo.pulses_by_joint(self.model, list(pulses_by_channel)).items()}

    def frame(self, sent: SentFrame) -> None:
        """A setpoint the streamer wrote: the `frame` event and the commanded pose, exactly as sent.

        Only the event when the report came after its stream was cancelled: whatever cancelled it (a stop, a
        newer motion) shows the pose from then on, and a stop's read-back of the board is newer than the
        frame. Timestamps cannot decide this: a descheduled streamer thread stamps its frame late.
        """
        setpoint = sent.setpoint
        if sent.stream_cancelled:  # on the wire all the same: its event says so, the picture stays
            assert self.model is not None
            self._frame_event(servo.pulses_by_joint(self.model, list(setpoint.pulses)))
            return
        if setpoint.joints:
            self.show_pose(setpoint.joints, setpoint.pulses)
        else:  # raw pulses (a stream that carried no angles): show them, keep the joints as they were
            self.show_pulses(setpoint.pulses)
        self._frame_event(self.state.pulses_us)
        self.publish()

    def _frame_event(self, pulses_by_joint: dict[str, Any]) -> None:
        self.bus.publish(Event("frame", time.monotonic(), {"pulses_us": {k: int(v) for k, v in pulses_by_joint.items()}}))

    # ------------------------------------------------------------------ state events

    def publish(self, now: bool = False) -> None:
        """Emit a `state` event, coalesced to STATE_EVENT_PERIOD_S unless ``now``."""
        if now or self.loop is None:
            if self._state_flush is not None:
                self._state_flush.cancel()
                self._state_flush = None
            self._emit_state()
            return
        if self._state_flush is None:
            self._state_flush = self.loop.call_later(STATE_EVENT_PERIOD_S, self._emit_state)

    def _emit_state(self) -> None:
        self._state_flush = None
        s = self.state
        self.emit(
            "state",
            joints=[round(v, 3) for v in s.joints],
            targets=[round(v, 3) for v in s.targets],
            pulses_us=dict(s.pulses_us),
            tip={"x": round(s.tip.x, 2), "y": round(s.tip.y, 2), "z": round(s.tip.z, 2), "pitch": round(s.tip.pitch, 2)},
            moving=s.moving,
            estopped=s.estopped,
            holding=s.holding,
            speed_percent=s.speed_percent,
            recording=s.recording,
        )
