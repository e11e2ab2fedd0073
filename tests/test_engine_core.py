"""The engine's small parts: events, the bus, the state snapshot, the script reader, and layering."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from console.errors import UserError
from console.events import Event, EventBus
from console.headless import JsonPrinter, read_script
from console.state import ArmState


def test_event_json_is_flat_with_type_and_time_first() -> None:
    event = Event("intent", 12.5, {"name": "gripper", "slots": {"action": "open"}})
    assert event.to_json() == {"type": "intent", "t": 12.5, "name": "gripper", "slots": {"action": "open"}}
    assert list(event.to_json())[:2] == ["type", "t"]
    # A field cannot shadow the type or the time.
    assert Event("x", 1.0, {"type": "y", "t": 9}).to_json() == {"type": "x", "t": 1.0}
    assert Event.now("error", message="m").t > 0


def test_a_failing_listener_does_not_silence_the_others() -> None:
    bus = EventBus()
    seen: list[str] = []

    def broken(event: Event) -> None:
        raise RuntimeError("a view's bug")

    bus.subscribe(broken)
    unsubscribe = bus.subscribe(lambda e: seen.append(e.type))
    bus.publish(Event("state", 0.0))
    assert seen == ["state"]
    unsubscribe()
    bus.publish(Event("state", 0.0))
    assert seen == ["state"]


def test_state_snapshot_is_json() -> None:
    state = ArmState()
    state.errors.append({"t": 1.0, "message": "x"})
    snapshot = json.loads(json.dumps(state.to_json()))
    assert snapshot["joints"] == [0.0] * 6 and snapshot["link"]["state"] == "disconnected"
    assert snapshot["errors"] == [{"t": 1.0, "message": "x"}]
    assert state.last_transcript is state.last_final


def test_printer_writes_one_json_line_per_event_and_skips_types() -> None:
    import io

    out = io.StringIO()
    printer = JsonPrinter(out, skip=frozenset({"frame"}))
    printer(Event("frame", 1.0, {"pulses_us": {"base": 1500}}))
    printer(Event("state", 2.0, {"pulses_us": {"base": 1500}, "joints": [0.0]}))
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["type"] == "state"


def test_script_reader_skips_blank_lines_and_comments(tmp_path) -> None:
    script = tmp_path / "s.txt"
    script.write_text("# warm up\n\n  open the gripper  \n# done\nclose the gripper\n")
    assert read_script(script) == ["open the gripper", "close the gripper"]
    with pytest.raises(UserError, match="no such script file"):
        read_script(tmp_path / "missing.txt")


def test_the_engine_imports_no_ui_and_no_audio_device_library() -> None:
    code = (
        "import sys, console.engine, console.engine.core, console.engine.voice, console.headless;"
        "bad = [m for m in ('textual', 'sounddevice', 'vosk') if m in sys.modules];"
        "print(','.join(bad))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""


def test_the_engine_implements_every_method_of_its_interface_with_the_same_parameters():
    """The TUI is typed against EngineAPI; an Engine that drifted from it would fail only at run time."""
    import inspect

    from console.config import Config
    from console.engine.api import EngineAPI
    from console.engine.core import Engine

    members = [name for name in dir(EngineAPI) if not name.startswith("_")]
    assert {"state", "motion_refusal", "check_pose", "shutdown", "prepare"} <= set(members)
    for name in members:
        wanted = getattr(EngineAPI, name)
        assert hasattr(Engine, name), f"Engine has no {name}"
        if callable(wanted):
            have = getattr(Engine, name)
            assert list(inspect.signature(have).parameters) == list(inspect.signature(wanted).parameters), name
            assert inspect.iscoroutinefunction(have) == inspect.iscoroutinefunction(wanted), name
    for name in EngineAPI.__annotations__:  # the plain attributes
        assert name in vars(Engine(Config(), sim=True, listen="off")), f"Engine has no attribute {name}"
