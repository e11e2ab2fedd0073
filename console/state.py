"""ArmState: the one picture of the arm and the console that every view renders.

The engine owns the single instance and is the only writer; views (the TUI
panels, the headless printer, tests) read it, usually when an event tells them
something changed. Joint vectors are tuples so that a view cannot change the
engine's picture by accident; the engine replaces them instead of editing.

Angles are degrees in the JOINTS order of docs/ARCHITECTURE.md; ``pulses_us``
is keyed by joint name and holds exactly the pulses last sent on the wire.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")

RTT_HISTORY = 60  # round-trip samples kept for the link panel's sparkline
ERROR_HISTORY = 50


@dataclass(slots=True)
class TipState:
    """Fingertip pose from the forward kinematics of the commanded joints (mm, degrees)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(slots=True)
class LinkInfo:
    """What the link panel shows. ``stats`` is a plain-dict snapshot of the link's LinkStats."""

    state: str = "disconnected"
    port: str | None = None
    baud: int | None = None
    board: str | None = None
    simulated: bool = False
    stats: dict[str, Any] = field(default_factory=dict)
    rtt_ms: deque[float] = field(default_factory=lambda: deque(maxlen=RTT_HISTORY))
    last_status: dict[str, Any] | None = None

    @property
    def up(self) -> bool:
        return self.state in ("up", "degraded")


@dataclass(slots=True)
class ArmState:
    """Everything the console knows, in one place. Written by the engine only."""

    joints: tuple[float, ...] = (0.0,) * 6  # last commanded angles
    targets: tuple[float, ...] = (0.0,) * 6  # where the current motion (or the last one) is going
    pulses_us: dict[str, int] = field(default_factory=dict)  # by joint, as last sent on the wire
    tip: TipState = field(default_factory=TipState)
    points: tuple[tuple[float, float, float], ...] = ()  # base, shoulder, elbow, wrist, tip (mm): the arm drawing
    link: LinkInfo = field(default_factory=LinkInfo)

    listening: str = "off"  # "on" | "off" | "push_to_talk"
    voice_available: bool = False
    voice_reason: str = "voice not started"
    voice_profile: str = ""  # the voice profile the recognizer uses ("" the base model)
    voice_profile_problem: str = ""  # why the configured profile is not in use (the base model is)
    voice_paused: str = ""  # why nothing heard is executed now (a screen such as calibration), "" normally
    mic_level_dbfs: float = -120.0
    partial_text: str = ""
    last_final: dict[str, Any] | None = None  # {"text", "confidence", "outcome"}: what became of it, once known
    earlier_final: dict[str, Any] | None = None  # the final before it ("what did you hear", asked by voice)
    last_reply: dict[str, Any] | None = None  # {"text", "topic"}: the console's latest answer to a question

    last_intent: dict[str, Any] | None = None  # {"name", "slots", "confidence", "source", "text"}
    last_rejection: dict[str, Any] | None = None  # {"text", "reason", "source"}
    last_plan: dict[str, Any] | None = None  # {"description", "steps"}
    progress: dict[str, Any] | None = None  # {"label", "fraction"} of the motion in progress
    pending_confirmation: dict[str, Any] | None = None  # {"reason", "timeout_s"}
    recording: dict[str, Any] | None = None  # {"name", "steps", "live"} while a sequence is being recorded

    estopped: bool = False
    moving: bool = False
    speed_percent: int = 100
    holding: bool = False  # the gripper holds an object (set by grip/pick, cleared by release/place)
    errors: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=ERROR_HISTORY))

    @property
    def last_transcript(self) -> dict[str, Any] | None:
        """Alias used by docs/ARCHITECTURE.md for the last final transcript."""
        return self.last_final

    def joints_by_name(self) -> dict[str, float]:
        return dict(zip(JOINTS, self.joints, strict=True))

    def to_json(self) -> dict[str, Any]:
        """A JSON-friendly snapshot (for `status`, logs and tests)."""
        return {
            "joints": list(self.joints),
            "targets": list(self.targets),
            "pulses_us": dict(self.pulses_us),
            "tip": asdict(self.tip),
            "points": [list(p) for p in self.points],
            "link": {
                "state": self.link.state,
                "port": self.link.port,
                "baud": self.link.baud,
                "board": self.link.board,
                "simulated": self.link.simulated,
                "stats": dict(self.link.stats),
            },
            "listening": self.listening,
            "voice_available": self.voice_available,
            "voice_reason": self.voice_reason,
            "voice_profile": self.voice_profile,
            "voice_profile_problem": self.voice_profile_problem,
            "voice_paused": self.voice_paused,
            "last_intent": self.last_intent,
            "last_rejection": self.last_rejection,
            "last_plan": self.last_plan,
            "estopped": self.estopped,
            "moving": self.moving,
            "speed_percent": self.speed_percent,
            "holding": self.holding,
            "recording": self.recording,
            "errors": list(self.errors),
        }
