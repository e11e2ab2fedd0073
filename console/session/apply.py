"""A recorded event -> the ArmState the panels render: what the engine's own reporting did when it happened.

Why its own piece: the TUI renders ``ArmState`` and nothing else, so a replay is faithful exactly when it
rebuilds the state the live engine had. The engine set its state and then published the event that says so;
this module runs that backwards, one event type at a time, from the fields the events carry (the same
fields docs/engine.md lists). The arm drawing is recomputed from the recorded joints by the core's forward
kinematics, as ``StatePublisher.show_pose`` computed it; nothing else is recomputed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from console.arm import kinematics
from console.arm.model import ArmModel
from console.state import ArmState, TipState

__all__ = ["StateReplayer"]


class StateReplayer:
    """Applies recorded events to ``state`` (the replay's ArmState); ``model`` draws the arm."""

    def __init__(self, state: ArmState, model: ArmModel, header: dict[str, Any]) -> None:
        self.state = state
        self.model = model
        link = state.link
        link.port, link.baud, link.board = header.get("port"), header.get("baud"), header.get("board")
        link.simulated = bool(header.get("sim"))
        self._handlers: dict[str, Callable[[dict[str, Any]], None]] = {
            "state": self._state, "frame": self._frame, "link": self._link, "transcript": self._transcript,
            "intent": self._intent, "rejected": self._rejected, "plan": self._plan, "progress": self._progress,
            "confirm": self._confirm, "confirmed": self._confirmed, "estop": self._estop, "resume": self._resume,
            "listening": self._listening, "level": self._level, "error": self._error, "reply": self._reply,
            "speed": self._speed, "recording": self._recording,
        }

    def apply(self, event: dict[str, Any]) -> None:
        handler = self._handlers.get(str(event.get("type")))
        if handler is not None:
            try:
                handler(event)
            except (TypeError, ValueError, KeyError, AttributeError):  # a damaged line: the rest still plays
                pass

    # ------------------------------------------------------------------ the pose

    def _state(self, e: dict[str, Any]) -> None:
        s = self.state
        if "joints" in e:
            s.joints = tuple(float(v) for v in e["joints"])
            q = list(s.joints)
            s.points = tuple(kinematics.points(self.model, q).as_list())
            roll = float(kinematics.forward(self.model, q).roll)
            tip = e.get("tip") or {}
            s.tip = TipState(float(tip.get("x", 0.0)), float(tip.get("y", 0.0)), float(tip.get("z", 0.0)),
                             float(tip.get("pitch", 0.0)), roll)
        if "targets" in e:
            s.targets = tuple(float(v) for v in e["targets"])
        if isinstance(e.get("pulses_us"), dict):
            s.pulses_us = {str(k): int(v) for k, v in e["pulses_us"].items()}
        for name in ("moving", "estopped", "holding"):
            if name in e:
                setattr(s, name, bool(e[name]))
        if "speed_percent" in e:
            s.speed_percent = int(e["speed_percent"])
        if "recording" in e:
            s.recording = e["recording"]
        if not s.moving:
            s.progress = None

    def _frame(self, e: dict[str, Any]) -> None:
        if isinstance(e.get("pulses_us"), dict):
            self.state.pulses_us = {str(k): int(v) for k, v in e["pulses_us"].items()}

    def _link(self, e: dict[str, Any]) -> None:
        link = self.state.link
        link.state = str(e.get("state", link.state))
        link.port = e.get("port", link.port)
        link.board = e.get("board", link.board)
        stats = e.get("stats")
        if isinstance(stats, dict):
            link.stats = dict(stats)
            history = stats.get("rtt_history_ms")
            if isinstance(history, list):
                link.rtt_ms.clear()
                link.rtt_ms.extend(float(v) for v in history[-link.rtt_ms.maxlen:] if v is not None)

    # ------------------------------------------------------------------ words

    def _transcript(self, e: dict[str, Any]) -> None:
        s = self.state
        if e.get("kind") == "partial":
            s.partial_text = str(e.get("text", ""))
            return
        s.partial_text = ""
        s.earlier_final = s.last_final
        s.last_final = {"text": e.get("text", ""), "confidence": e.get("confidence", 0.0), "outcome": None}

    def _intent(self, e: dict[str, Any]) -> None:
        self.state.last_intent = {k: e.get(k) for k in ("name", "slots", "confidence", "source", "text")}
        self._outcome(e, f"understood it as {e.get('name')}", final=False)

    def _rejected(self, e: dict[str, Any]) -> None:
        self.state.last_rejection = {k: e.get(k) for k in ("text", "reason", "source")}
        self._outcome(e, f"did not act on it: {e.get('reason')}", final=True)

    def _outcome(self, e: dict[str, Any], outcome: str, *, final: bool) -> None:
        heard = self.state.last_final
        if e.get("source") == "voice" and heard is not None and heard["text"] == e.get("text") \
                and (final or not heard["outcome"]):
            heard["outcome"] = outcome

    def _plan(self, e: dict[str, Any]) -> None:
        self.state.last_plan = {"description": e.get("description"), "steps": e.get("steps")}

    def _progress(self, e: dict[str, Any]) -> None:
        self.state.progress = {k: v for k, v in e.items() if k not in ("type", "t")}

    def _reply(self, e: dict[str, Any]) -> None:
        self.state.last_reply = {"text": e.get("text"), "topic": e.get("topic")}

    # ------------------------------------------------------------------ safety, voice, errors

    def _confirm(self, e: dict[str, Any]) -> None:
        self.state.pending_confirmation = {"reason": e.get("reason"), "timeout_s": e.get("timeout_s")}

    def _confirmed(self, e: dict[str, Any]) -> None:
        self.state.pending_confirmation = None

    def _estop(self, e: dict[str, Any]) -> None:
        self.state.estopped = True

    def _resume(self, e: dict[str, Any]) -> None:
        self.state.estopped = False

    def _speed(self, e: dict[str, Any]) -> None:
        self.state.speed_percent = int(e.get("percent", self.state.speed_percent))

    def _recording(self, e: dict[str, Any]) -> None:
        if "recording" in e:
            self.state.recording = e["recording"]

    def _listening(self, e: dict[str, Any]) -> None:
        s = self.state
        s.listening = str(e.get("mode", s.listening))
        s.voice_available = bool(e.get("available", s.voice_available))
        s.voice_reason = str(e.get("reason", s.voice_reason) or "")

    def _level(self, e: dict[str, Any]) -> None:
        self.state.mic_level_dbfs = float(e.get("dbfs", -120.0))

    def _error(self, e: dict[str, Any]) -> None:
        self.state.errors.append({"t": time.monotonic(), "message": e.get("message")})
