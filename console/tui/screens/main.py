"""The main screen: every panel at once, the jog keys, and the command line.

Motion keys are checked against the state in ``check_action``: when the link is
down or the e-stop is latched they are *disabled* (greyed in the footer) and a
press says why in a notification, rather than doing nothing silently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from textual import events
from textual.app import ComposeResult
from textual.containers import Horizontal
from textual.screen import Screen
from textual.widgets import Footer, Input

from console.tui.keymap import main_bindings
from console.tui.widgets.arm_view import ArmView
from console.tui.widgets.command_line import CommandLine
from console.tui.widgets.event_log import EventLog
from console.tui.widgets.intent import IntentPanel
from console.tui.widgets.joints import JointsPanel
from console.tui.widgets.link import LinkPanel
from console.tui.widgets.status_bar import StatusBar
from console.tui.widgets.voice import VoicePanel

if TYPE_CHECKING:
    from console.tui.app import ArmConsoleApp

MOTION_ACTIONS = frozenset({"jog", "jog_cartesian", "gripper", "home"})
#: What a replayed session refuses besides motion (each would change the arm, the link or the files).
REPLAY_REFUSED = frozenset({"undo", "speed", "toggle_listening", "push_to_talk", "demo", "train_voice",
                            "focus_command", "poses", "ports", "toggle_link", "calibrate"})
REPLAY_ACTIONS = frozenset({"replay_pause", "replay_step", "replay_seek", "replay_speed"})


class MainScreen(Screen):
    BINDINGS = main_bindings()

    app: ArmConsoleApp

    def __init__(self, limits: list[tuple[str, float, float]], reach_mm: float) -> None:
        super().__init__(id="main")
        self._limits = limits
        self._reach = reach_mm

    def compose(self) -> ComposeResult:
        yield StatusBar(id="status")
        with Horizontal(id="row-arm"):
            yield JointsPanel(self._limits)
            yield ArmView(self._reach)
        with Horizontal(id="row-voice"):
            yield VoicePanel()
            yield IntentPanel()
        with Horizontal(id="row-link"):
            yield LinkPanel()
            yield EventLog()
        yield CommandLine()
        yield Footer()

    def show(self, state: Any, step_text: str, replay_text: str | None = None) -> None:
        """Render the state into every panel (called by the app's refresh tick, never per event)."""
        self.query_one(StatusBar).show(state, step_text, replay_text)
        for panel in (JointsPanel, ArmView, VoicePanel, IntentPanel, LinkPanel):
            self.query_one(panel).show(state)

    def log_event(self, event: Any) -> None:
        self.query_one(EventLog).add(event)
        self.query_one(IntentPanel).note(event)

    # ----------------------------------------------------------------- enabled / disabled actions

    def motion_disabled_reason(self) -> str | None:
        """Why motion keys are disabled right now (the engine's own refusal, plus the key that helps), or None."""
        if not self.app.engine_started:
            return "the engine has not started"
        engine = self.app.engine
        reason = engine.motion_refusal()
        if reason is None:
            return None
        if engine.replay is not None:
            return reason
        hint = "ctrl+r resumes" if engine.state.estopped else "k connects, P chooses a port"
        return f"{reason} ({hint})"

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        state = self.app.engine.state if self.app.engine_started else None
        replaying = self.app.engine.replay is not None
        if action in REPLAY_ACTIONS:
            return True if replaying else False  # hidden outside a replay
        if replaying and action in REPLAY_REFUSED:
            return None
        if action in MOTION_ACTIONS:
            return None if self.motion_disabled_reason() else True
        if action == "push_to_talk":
            return True if state is not None and state.listening == "push_to_talk" else None
        if action == "demo":
            return True if self.app.demo_clips else None
        return True

    def on_key(self, event: events.Key) -> None:
        """A press on a disabled binding: say why, so a refused key is never silent."""
        if isinstance(self.focused, Input):
            return
        active = self.active_bindings.get(event.key)
        if active is None or active.enabled:
            return
        action = active.binding.action.split("(")[0]
        reason = None
        if action in MOTION_ACTIONS or (action in REPLAY_REFUSED and self.app.engine.replay is not None):
            reason = self.motion_disabled_reason()
        elif action == "push_to_talk":
            reason = "push-to-talk needs listening mode push-to-talk: press l to switch modes"
        elif action == "demo":
            reason = "no demo recordings were found in console/tui/demo"
        if reason:
            self.notify(f"{active.binding.description}: {reason}", severity="warning", timeout=3)
            self.app.bell()

    # ----------------------------------------------------------------- actions (bodies live on the app)

    def action_jog(self, joint: str, direction: int) -> None:
        self.app.jog(joint, direction)

    def action_jog_cartesian(self, x: int, y: int, z: int) -> None:
        self.app.jog_cartesian(x, y, z)

    def action_step(self, delta: int) -> None:
        self.app.steps.change(delta)
        self.app.request_refresh()

    def action_gripper(self, action: str) -> None:
        self.app.engine.gripper(action)

    def action_home(self) -> None:
        self.app.engine.home()

    def action_undo(self) -> None:
        self.app.engine.undo()

    def action_speed(self, delta: int) -> None:
        state = self.app.engine.state
        self.app.engine.set_speed(min(100, max(5, state.speed_percent + delta)))

    def action_toggle_listening(self) -> None:
        self.app.toggle_listening()

    def action_push_to_talk(self) -> None:
        self.app.toggle_talking()

    def action_demo(self) -> None:
        self.app.play_next_demo()

    def action_focus_command(self) -> None:
        self.query_one(CommandLine).focus()

    def action_poses(self) -> None:
        self.app.open_pose_editor()

    def action_train_voice(self) -> None:
        self.app.open_training()

    def action_calibrate(self) -> None:
        self.app.open_calibration()

    def action_ports(self) -> None:
        self.app.open_port_chooser()

    def action_toggle_link(self) -> None:
        self.app.toggle_link()

    # ----------------------------------------------------------------- replay keys (a recorded session)

    def action_replay_pause(self) -> None:
        self.app.replay_control("toggle_pause")

    def action_replay_step(self) -> None:
        self.app.replay_control("step")

    def action_replay_seek(self, seconds: float) -> None:
        self.app.replay_control("seek", seconds)

    def action_replay_speed(self, factor: float) -> None:
        self.app.replay_control("change_speed", factor)

    async def on_input_submitted(self, event: Input.Submitted) -> None:
        text = event.value.strip()
        line = self.query_one(CommandLine)
        line.remember(text)
        line.value = ""
        if text:
            self.app.engine.submit_text(text, source="keyboard")
