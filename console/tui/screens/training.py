"""Train my voice: the enrollment prompts read into the microphone, one by one, as a screen.

The same flow as ``armconsole train NAME`` (console/voice/enrollment_session.py: the console's microphone
source and end-of-speech detection, enrollment.py's checks, takes kept as accepted, the same build), shown
here. Why it is built as it is:

- **The arm must not move on anything said here.** The prompts are commands ("open claw a little bit"):
  the engine's listening is switched off while the screen is open (its microphone closed, so nothing
  reaches its recognizer), the app refuses to switch it back on meanwhile, and the mode it had is restored
  when the screen closes.
- **Nothing blocks the UI.** One worker runs the flow and only posts messages; the checks and the build run
  in threads (``asyncio.to_thread``); level messages are coalesced to ``LEVEL_PERIOD_S``.
- **Escape keeps what was done.** Accepted takes are on disk already; the next visit continues at the
  first missing prompt.
"""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING, Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.markup import escape
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Footer, Static

from console.errors import UserError
from console.tui.widgets.panel import MarkupLine
from console.tui.widgets.render import level_meter, progress_bar
from console.voice.enrollment_session import MAX_TRIES, NO_SPEECH_S

if TYPE_CHECKING:
    from console.tui.app import ArmConsoleApp

LEVEL_PERIOD_S = 1 / 15
REJECTIONS_SHOWN = 4


class Prompted(Message):
    """A prompt is being asked (``attempt`` > 1: again, after a rejection)."""

    def __init__(self, prompt_id: str, text: str, position: int, total: int, accepted: int, attempt: int) -> None:
        super().__init__()
        self.prompt_id, self.text, self.position, self.total = prompt_id, text, position, total
        self.accepted, self.attempt = accepted, attempt


class Level(Message):
    """The microphone's level during a take, and whether the end-of-speech detector hears speech."""

    def __init__(self, dbfs: float, speaking: bool) -> None:
        super().__init__()
        self.dbfs, self.speaking = dbfs, speaking


class Verdict(Message):
    """A take was checked: ``reason`` None when it was accepted (and kept)."""

    def __init__(self, prompt_id: str, reason: str | None, accepted: int) -> None:
        super().__init__()
        self.prompt_id, self.reason, self.accepted = prompt_id, reason, accepted


class Status(Message):
    """A line of what is happening (starting, building, done, failed); ``done`` ends the flow."""

    def __init__(self, text: str, done: bool = False, error: bool = False) -> None:
        super().__init__()
        self.text, self.done, self.error = text, done, error


class TrainingScreen(Screen):
    """``TrainingScreen(name, count=None, no_speech_s=...)``: enroll profile ``name`` (``count`` prompts for a
    new session, default 30; a pending session keeps its own)."""

    BINDINGS = [Binding("escape", "leave", "Leave (accepted takes are kept)", show=True)]

    app: ArmConsoleApp

    def __init__(self, name: str, *, count: int | None = None, no_speech_s: float = NO_SPEECH_S,
                 device: Any = None) -> None:
        super().__init__(id="training")
        self.profile_name = name
        self.count = count
        self.no_speech_s = no_speech_s
        self.device = device
        self.total = 0
        self.accepted = 0
        self.prompt: Prompted | None = None
        self.rejections: list[str] = []  # the last few shown, "id: reason"
        self.rejected_takes = 0
        self.finished = False
        self.result: str = ""  # the last status line (tests and the report read it)
        self.spoke = False  # the meter showed speech at least once
        self._resume_listening = "off"
        self._last_level = 0.0

    def compose(self) -> ComposeResult:
        with Vertical(id="training-body", classes="panel") as body:
            body.border_title = f"Train my voice: profile {self.profile_name}"
            yield MarkupLine("", id="training-progress")
            yield MarkupLine("[$arm-muted]starting…[/]", id="training-prompt")
            yield MarkupLine(level_meter(-120.0, 40), id="training-meter")
            yield Static("", id="training-rejections")
            yield Static("", id="training-status")
        yield Footer()

    def on_mount(self) -> None:
        self.app.voice_training = True
        self._resume_listening = self.app.engine.state.listening
        self.run_worker(self._guarded_flow(), name="voice-training", group="voice-training", exclusive=True,
                        exit_on_error=False)

    def on_unmount(self) -> None:
        self.app.voice_training = False

    def action_leave(self) -> None:
        """Back to the console: the flow stops (accepted takes are on disk) and listening is as it was.
        (Quitting from here restores nothing: the engine is shutting down.)"""
        self.workers.cancel_group(self, "voice-training")
        self.app.voice_training = False
        if self._resume_listening != "off":
            self.app.set_listening(self._resume_listening)
        self.app.pop_screen()

    # ----------------------------------------------------------------- the worker (posts messages only)

    async def _guarded_flow(self) -> None:
        """The flow; whatever goes wrong in it is a line on this screen, never the end of the console."""
        try:
            await self._flow()
        except UserError as err:  # the microphone went away, a tool failed: the accepted takes are kept
            self.post_message(Status(f"{err} (accepted takes are kept: open this screen again to continue)",
                                     done=True, error=True))
        except Exception as err:  # noqa: BLE001 - a bug here must not take the arm's console down
            self.post_message(Status(f"voice training failed: {type(err).__name__}: {err}", done=True, error=True))

    async def _flow(self) -> None:
        from console.voice.audio import MicrophoneSource
        from console.voice.enrollment_session import TakeRecorder

        engine = self.app.engine
        if engine.state.listening != "off":
            await engine.set_listening("off")  # nothing said here may reach the engine's recognizer
        try:
            session = await asyncio.to_thread(self._open_session)
        except UserError as err:
            self.post_message(Status(str(err), done=True, error=True))
            return
        recorder = TakeRecorder(MicrophoneSource(self.device if self.device is not None else self._config_device()))
        try:
            try:
                await recorder.open()
            except UserError as err:
                self.post_message(Status(f"microphone: {err}", done=True, error=True))
                return
            await self._prompts(session, recorder)
        finally:
            recorder.close()
        await self._build(session)

    def _open_session(self) -> Any:
        from console.voice import grammar as grammar_module
        from console.voice.enrollment import DEFAULT_METHODS
        from console.voice.enrollment_session import TrainingSession
        from console.voice.recognizers import sphinx_adaptation

        sphinx_adaptation.tool_paths(DEFAULT_METHODS)  # what to install, before anyone reads 30 prompts
        voice = self.app.engine.config.voice
        grammar = grammar_module.load_grammar(list(voice.grammar_files))
        session = TrainingSession.open(self.profile_name, grammar, self.count)
        session.prepare()
        return session

    def _config_device(self) -> Any:
        device = self.app.engine.config.voice.device
        return device if device not in ("", "default", None) else None

    async def _prompts(self, session: Any, recorder: Any) -> None:
        total = len(session.prompts)
        for prompt in session.remaining():
            for attempt in range(1, MAX_TRIES + 1):
                self.post_message(Prompted(prompt.id, prompt.text, session.position(prompt), total,
                                           len(session.accepted()), attempt))
                samples = await recorder.take(self._level, no_speech_s=self.no_speech_s)
                take = await asyncio.to_thread(session.record, prompt, samples, recorder.lost_audio)
                self.post_message(Verdict(prompt.id, take.reason, len(session.accepted())))
                if take.reason is None:
                    break

    async def _build(self, session: Any) -> None:
        from console.voice import enrollment

        accepted = len(session.accepted())
        if not session.enough:
            self.post_message(Status(f"{accepted} of {len(session.prompts)} takes accepted; a profile needs at "
                                     f"least {enrollment.MIN_USABLE}: open this screen again to record the rest",
                                     done=True, error=True))
            return
        self.post_message(Status(f"building voice profile {session.name!r} from {accepted} takes…"))
        try:
            report = await asyncio.to_thread(session.build)
        except UserError as err:
            self.post_message(Status(f"the profile was not built: {err}", done=True, error=True))
            return
        built = (f"voice profile {report.profile!r} built from {report.used} recordings in {report.seconds:.1f} s: "
                 f"{report.path}")
        keep = (f"to use it at every start: [voice] profile = \"{report.profile}\" in the config, or "
                f"`armconsole run --profile {report.profile}`")
        self.post_message(Status(f"{built}\nloading it…"))
        problem = await self.app.engine.use_voice_profile(report.profile)
        if problem is None:
            self.post_message(Status(f"{built}\nin use now; {keep}", done=True))
        else:
            self.post_message(Status(f"{built}\nnot in use: {problem}; {keep}", done=True, error=True))

    def _level(self, dbfs: float, speaking: bool) -> None:
        now = time.monotonic()
        if now - self._last_level >= LEVEL_PERIOD_S:
            self._last_level = now
            self.post_message(Level(dbfs, speaking))

    # ----------------------------------------------------------------- messages -> widgets

    def on_prompted(self, message: Prompted) -> None:
        self.prompt, self.total, self.accepted = message, message.total, message.accepted
        again = f"  [$arm-limit](try {message.attempt} of {MAX_TRIES})[/]" if message.attempt > 1 else ""
        self.query_one("#training-prompt", MarkupLine).set_markup(
            f"[$arm-muted]{message.prompt_id} · say:[/] [b]{escape(message.text)}[/b]{again}")
        self._show_progress()

    def on_level(self, message: Level) -> None:
        self.spoke = self.spoke or message.speaking
        state = "[$arm-ok]speech[/]" if message.speaking else "[$arm-muted]listening[/]"
        width = max(10, self.query_one("#training-meter").content_size.width - 20)
        self.query_one("#training-meter", MarkupLine).set_markup(
            f"{level_meter(message.dbfs, width)} {message.dbfs:4.0f} dB {state}")

    def on_verdict(self, message: Verdict) -> None:
        self.accepted = message.accepted
        if message.reason is not None:
            self.rejected_takes += 1
            self.rejections = [*self.rejections, f"{message.prompt_id}: {message.reason}"][-REJECTIONS_SHOWN:]
            lines = "\n".join(f"[$arm-rejected]rejected[/] {escape(r)}" for r in self.rejections)
            self.query_one("#training-rejections", Static).update(lines)
        self._show_progress()

    def on_status(self, message: Status) -> None:
        self.result = message.text
        colour = "$arm-rejected" if message.error else "$arm-ok" if message.done else "$arm-muted"
        self.query_one("#training-status", Static).update(f"[{colour}]{escape(message.text)}[/]")
        if message.done:
            self.finished = True
            self.query_one("#training-prompt", MarkupLine).set_markup(
                "[$arm-muted]done: escape goes back to the console[/]")

    def _show_progress(self) -> None:
        if not self.total:
            return
        asking = self.prompt.position if self.prompt is not None else 0
        self.query_one("#training-progress", MarkupLine).set_markup(
            f"prompt {asking} of {self.total}  {progress_bar(self.accepted / self.total, 20)}  "
            f"{self.accepted} accepted")
