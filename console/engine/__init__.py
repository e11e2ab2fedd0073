"""The engine: one asyncio orchestrator that owns the console's tasks and its one ArmState.

``from console.engine import Engine, ArmState, Event`` is the public face; the pieces, one idea each:

| module | what it holds |
| --- | --- |
| ``core.py`` | ``Engine``: the facade and its life cycle, stop / e-stop / resume, keyboard actions |
| ``api.py`` | ``EngineAPI``: the interface the TUI and the headless runner use, and nothing more |
| ``reporting.py`` | events, refusals, errors, spoken replies, the ArmState (``StatePublisher``) |
| ``dispatch.py`` | the command queue, key take-over, confirmations, planning, recording (``Dispatcher``) |
| ``motion_control.py`` | the one motion at a time, stops, where the arm is afterwards (``MotionControl``) |
| ``commands.py`` | the control intents that act at once (stop, resume, yes/cancel, speed, ...): one table |
| ``link_supervisor.py`` | the arm's link: connect (starting the simulated arm), monitor, close |
| ``recording.py`` | recording a sequence step by step or live |
| ``voice.py`` | the voice pipeline: audio sources -> the recognizer process (``console.voice.recognizer_process``) -> the engine |

The names are loaded on first use (``__getattr__`` below) rather than at import, so that importing one
piece of the package does not drag in the whole engine (planner, serial link, numpy-heavy kinematics).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["ArmState", "Engine", "Event", "Refused"]

if TYPE_CHECKING:
    from console.engine.core import Engine, Refused
    from console.events import Event
    from console.state import ArmState


def __getattr__(name: str) -> Any:
    if name in ("Engine", "Refused"):
        from console.engine import core

        return getattr(core, name)
    if name == "Event":
        from console.events import Event

        return Event
    if name == "ArmState":
        from console.state import ArmState

        return ArmState
    raise AttributeError(f"module 'console.engine' has no attribute {name!r}")
