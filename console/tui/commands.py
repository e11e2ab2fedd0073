"""The command palette (ctrl+p): the console's commands, found by typing part of their name.

Commands are built fresh each time the palette opens, so the pose list and the
link state are current: "Go to pose home", "Connect: simulated arm",
"Theme: light", "Demo: play 02-open-the-gripper", ...
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import partial
from typing import TYPE_CHECKING

from textual.command import DiscoveryHit, Hit, Hits, Provider

if TYPE_CHECKING:
    from console.tui.app import ArmConsoleApp

Command = tuple[str, str, Callable[[], object]]


def console_commands(app: ArmConsoleApp) -> Iterator[Command]:
    """(title, help, callback) for everything the palette offers, given the app's current state."""
    engine = app.engine
    poses = engine.poses.names() if engine.poses is not None else []
    for name in poses:
        yield f"Go to pose {name}", "move the arm to this saved pose", partial(engine.goto_pose, name)
    yield "Pose editor", "list, save, rename, delete and edit poses", app.open_pose_editor
    yield "Home", "move the arm to its home pose", engine.home
    yield "Undo last motion", "back to the pose before the last motion (ctrl+z)", engine.undo
    yield "Emergency stop", "stop now and latch until resume", app.action_estop
    yield "Resume", "clear the emergency-stop latch", app.action_resume
    if engine.state.link.up:
        yield "Disconnect", "stop, hold and close the serial link", app.toggle_link
    yield "Connect: simulated arm", "start the simulated arm and connect to it", partial(app.connect, None)
    yield "Connect: choose a port…", "pick a serial port or the simulated arm", app.open_port_chooser
    for mode in ("on", "off", "push_to_talk"):
        yield f"Listening: {mode}", "microphone mode", partial(app.set_listening, mode)
    yield "Calibrate the servos", "joint by joint: reference positions, end stops, test sweep, save", \
        app.open_calibration
    yield "Train my voice", "read the enrollment prompts into the microphone: a voice profile", app.open_training
    yield from _voice_profiles(app)
    for clip in app.demo_clips:
        yield f"Demo: play {clip.stem}", "a bundled sample command through the real recognizer", partial(
            app.play_demo_clip, clip)
    for theme in app.console_theme_names():
        yield f"Theme: {theme}", "switch the colour theme", partial(setattr, app, "theme", theme)
    yield "Help: keys", "every key binding", app.action_help


def _voice_profiles(app: ArmConsoleApp) -> Iterator[Command]:
    """One command per trained profile (`armconsole train` in another terminal counts too), and the base model."""
    from console.voice import profiles

    engine = app.engine
    if engine.config.voice.backend != "pocketsphinx":
        return
    current = engine.state.voice_profile
    for entry in profiles.list_profiles():
        if entry["name"] != current and "problem" not in entry:
            yield (f"Voice profile: {entry['name']}", f"recognize with this trained voice ({entry['recordings']} "
                   "recordings) from now on", partial(app.use_voice_profile, entry["name"]))
    if current:
        yield "Voice profile: base model", "recognize without a trained voice", partial(app.use_voice_profile, "")


class ConsoleCommands(Provider):
    def _commands(self) -> list[Command]:
        return list(console_commands(self.app))  # type: ignore[arg-type]

    async def discover(self) -> Hits:
        for title, help_text, callback in self._commands():
            yield DiscoveryHit(title, callback, help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for title, help_text, callback in self._commands():
            score = matcher.match(title)
            if score > 0:
                yield Hit(score, matcher.highlight(title), callback, help=help_text)
