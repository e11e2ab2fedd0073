"""ArmConsoleApp: the Textual view of the engine.

The app owns no arm logic. It

- subscribes to the engine's events and keeps only a "something changed"
  flag plus a bounded list of log-worthy events (the engine runs on this same
  asyncio loop, so the callback is cheap and never posts a message per frame);
- repaints the panels from ``engine.state`` on a timer at ``refresh_hz``
  (25 Hz by default), which coalesces 50 Hz frames, audio levels and link
  statistics into at most one repaint per tick;
- turns keys, the command line, the palette and the dialogs into engine calls.

Shutdown is safe by construction: whatever ends the app (ctrl+q, the terminal
closing, SIGHUP/SIGTERM over a dropped SSH session) runs ``engine.shutdown()``
before the loop ends, which stops the motion, holds, and closes the link.
"""

from __future__ import annotations

import contextlib
import gc
import os
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from textual.app import App
from textual.css.query import NoMatches
from textual.screen import Screen

from console.engine.api import EngineAPI
from console.tui.commands import ConsoleCommands
from console.tui.hangup import HangupGuard
from console.tui.jog import Deadman, JogSteps
from console.tui.keymap import app_bindings, keymap_from_config
from console.tui.screens.calibration import CalibrationScreen
from console.tui.screens.confirm import ConfirmScreen
from console.tui.screens.help import HelpScreen
from console.tui.screens.main import MainScreen
from console.tui.screens.poses import PoseEditor
from console.tui.screens.ports import PortChooser
from console.tui.screens.training import TrainingScreen
from console.tui.themes import DEFAULT_THEME, STYLESHEET, VARIABLE_DEFAULTS, discover_themes

DEMO_DIR = Path(__file__).resolve().parent / "demo"
DEMO_DECISION_DELAY_S = 1.5
LOG_BACKLOG = 200  # log-worthy events kept between two repaints (older ones are dropped, never queued)


def demo_clips() -> list[Path]:
    """The bundled sample command recordings, in play order (their names start with a number)."""
    return sorted(DEMO_DIR.glob("*.wav"))


def arm_model(engine: EngineAPI) -> Any:
    """The engine's arm model (its pure parts are built on first use: the screen is composed before start())."""
    if engine.model is None:
        engine.prepare()
    return engine.model


class ArmConsoleApp(App):
    """``ArmConsoleApp(engine)``. ``start_engine=False`` renders the engine's state as it is (tests,
    screenshots); ``demo`` plays the bundled recordings once the engine is up: True always, "auto" only
    when no microphone is listening and the arm is the simulated one (never a real arm unasked)."""

    TITLE = "Arm console"
    CSS_PATH = str(STYLESHEET)
    BINDINGS = app_bindings()
    COMMANDS = App.COMMANDS | {ConsoleCommands}

    def __init__(
        self,
        engine: EngineAPI,
        *,
        config: Any = None,
        start_engine: bool = True,
        demo: bool | str = "auto",
        refresh_hz: float = 25.0,
        theme: str | None = None,
        keys: dict[str, str] | None = None,
    ) -> None:
        super().__init__()
        self.engine = engine
        self.config = config if config is not None else getattr(engine, "config", None)
        self.start_engine = start_engine
        self.engine_started = not start_engine  # a not-started engine's state is rendered as it is
        self.demo = demo
        self.refresh_hz = refresh_hz
        tui = getattr(self.config, "tui", None)
        self.theme_name = theme or getattr(tui, "theme", None) or DEFAULT_THEME
        self.keymap = keymap_from_config(keys if keys is not None else getattr(tui, "keys", None))
        motion = getattr(self.config, "motion", None)
        self.steps = JogSteps(getattr(motion, "jog_step_deg", None), getattr(motion, "cartesian_step_mm", None))
        self.deadman = Deadman(self.set_timer, self._end_held_jog)
        self.demo_clips = demo_clips()
        self._demo_next = 0
        self._talking = False
        self._dirty = True
        self._news: deque[Any] = deque(maxlen=LOG_BACKLOG)
        self._unsubscribe = None
        self._hangup: HangupGuard | None = None
        self._bindings_key: tuple[Any, ...] = ()
        self._confirm_open = False
        self.voice_training = False  # the training screen is open: listening stays off meanwhile
        #: ``armconsole calibrate``: open the calibration screen once the engine is up (a list of joints, or
        #: [] for all); None: not at start.
        self.start_calibration: list[str] | None = None
        self._repaint_timer: Any = None
        self.repaints = 0  # counted by the benchmark
        # Loaded here, not on mount: a broken theme file is a ConfigError the CLI prints, not a crash.
        self.themes = discover_themes()

    # ----------------------------------------------------------------- set-up and shutdown

    def get_theme_variable_defaults(self) -> dict[str, str]:
        return dict(VARIABLE_DEFAULTS)

    def get_default_screen(self) -> Screen:
        model = arm_model(self.engine)
        return MainScreen(self.joint_limits(), float(model.l1 + model.l2 + model.l3))

    def on_mount(self) -> None:
        for theme in self.themes:
            self.register_theme(theme)
        if self.theme_name in self.available_themes:
            self.theme = self.theme_name
        else:
            self.theme = DEFAULT_THEME
            self.notify(f"unknown theme '{self.theme_name}' ([tui] theme); using {DEFAULT_THEME}. "
                        f"Themes: {', '.join(self.console_theme_names())}", severity="warning", timeout=8)
        if self.keymap:
            self.set_keymap(self.keymap)
        self._unsubscribe = self.engine.subscribe(self.engine_event)
        self._install_hangup_handler()
        self._repaint_timer = self.set_interval(1.0 / self.refresh_hz, self._repaint)
        if self.start_engine:
            self.run_worker(self._start_engine(), name="engine-start", group="engine")
        self.call_after_refresh(self._repaint)

    async def _start_engine(self) -> None:
        try:
            await self.engine.start()
        except Exception as err:  # noqa: BLE001 - show it; the app stays up so the user can read why
            self.notify(f"the engine did not start: {err}", severity="error", timeout=10)
            return
        self.engine_started = True
        self._dirty = True
        self.refresh_bindings()
        if self.start_calibration is not None:
            self.open_calibration(self.start_calibration or None)
        # Everything built so far (Textual's widgets, numpy, the grammar) lives for the whole session: move it
        # out of the collector's sight, so a full collection no longer stalls the 50 Hz setpoint stream for
        # tens of milliseconds (measured: 22-63 ms pauses, the largest part of the jitter tail; docs/engine.md).
        gc.freeze()
        # A microphone that fails reports it a moment after start(): decide about the demo a little later.
        self.set_timer(DEMO_DECISION_DELAY_S, self._maybe_autoplay_demo)

    def _maybe_autoplay_demo(self) -> None:
        if self._should_autoplay_demo():
            self.notify("no microphone listening: playing the bundled sample commands (press n for more)")
            self.run_worker(self._play_demo(self.demo_clips), group="demo", exclusive=True)

    def _should_autoplay_demo(self) -> bool:
        if not self.demo_clips or self.demo is False:
            return False
        if self.demo is True:
            return True
        state = self.engine.state
        microphone_live = state.listening == "on" and state.voice_available
        return state.link.simulated and not microphone_live

    def _install_hangup_handler(self) -> None:
        """SIGHUP/SIGTERM or a terminal that stops answering: stop the arm first, then end the app."""
        # Served to a browser (textual-serve's web driver): the server is the parent to watch (hangup.py).
        served = "web_driver" in os.environ.get("TEXTUAL_DRIVER", "")
        self._hangup = HangupGuard(self._stop_engine, self.exit, parent_pid=os.getppid() if served else None)
        self._hangup.install()

    async def _stop_engine(self) -> None:
        with contextlib.suppress(Exception):
            await self.engine.shutdown()

    async def on_unmount(self) -> None:
        if self._hangup is not None:
            self._hangup.close()
        if self._repaint_timer is not None:
            self._repaint_timer.stop()
        if self._unsubscribe is not None:
            self._unsubscribe()
        with contextlib.suppress(Exception):
            await self.engine.shutdown()

    # ----------------------------------------------------------------- engine events -> repaint

    def engine_event(self, event: Any) -> None:
        """Runs for every engine event (frames at 50 Hz included): mark dirty, keep news; nothing else."""
        self._dirty = True
        if event.type not in ("frame", "state", "level", "progress"):
            self._news.append(event)

    def request_refresh(self) -> None:
        self._dirty = True

    def _repaint(self) -> None:
        if not self._dirty:
            return
        main = self.main_screen()
        if main is None or not main.is_mounted:
            return  # starting up or shutting down: nothing to paint into (still dirty)
        self._dirty = False
        state = self.engine.state
        news, self._news = list(self._news), deque(maxlen=LOG_BACKLOG)
        try:
            for event in news:
                main.log_event(event)
            replay = self.engine.replay
            main.show(state, self.steps.describe(), replay.describe() if replay is not None else None)
        except NoMatches:
            return  # the panels are being torn down (the app is exiting)
        for event in news:
            if event.type == "confirm":
                self._open_confirmation(event)
            elif event.type == "estop":
                self.bell()
            elif event.type == "reply" and event.data.get("topic") == "abilities":
                self.action_help()  # "what can you do": the spoken summary, and the list on screen
        bindings_key = (state.estopped, state.link.state, state.listening, self.engine_started)
        if bindings_key != self._bindings_key:
            self._bindings_key = bindings_key
            self.refresh_bindings()
        self.repaints += 1

    def joint_limits(self) -> list[tuple[str, float, float]]:
        """(name, min_deg, max_deg) per joint in JOINTS order: what the bars and the pose editor show."""
        return [(spec.name, float(spec.min_deg), float(spec.max_deg)) for spec in arm_model(self.engine).joints]

    def check_pose(self, joints: list[float]) -> list[str]:
        """Problems with a joint vector (limits, table, reach), from the core's safety checks; empty = safe."""
        return list(self.engine.check_pose(joints))

    def last_rejection_reason(self) -> str | None:
        rejection = self.engine.state.last_rejection
        return str(rejection.get("reason")) if rejection else None

    def main_screen(self) -> MainScreen | None:
        for screen in self.screen_stack:
            if isinstance(screen, MainScreen):
                return screen
        return None

    # ----------------------------------------------------------------- app-wide actions

    def action_estop(self) -> None:
        """E-stop: bound with priority on the App, so it works on every screen and over every input."""
        self.engine.emergency_stop("keyboard")
        self._dirty = True

    def action_resume(self) -> None:
        self.engine.resume("keyboard")

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen(self.engine.phrasebook()))

    def action_next_theme(self) -> None:
        names = self.console_theme_names()
        current = names.index(self.theme) if self.theme in names else -1
        self.theme = names[(current + 1) % len(names)]
        self.notify(f"theme: {self.theme}", timeout=2)

    def console_theme_names(self) -> list[str]:
        return list(dict.fromkeys(theme.name for theme in self.themes))

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "resume":
            return True if self.engine.state.estopped and self.engine.replay is None else None
        return True

    def replay_control(self, name: str, *args: Any) -> None:
        """A replay key: the player (EngineAPI.replay) does it; the panels repaint at the next tick."""
        replay = self.engine.replay
        if replay is not None:
            getattr(replay, name)(*args)
            self._dirty = True

    # ----------------------------------------------------------------- what keys and commands do

    def jog(self, joint: str, direction: int) -> None:
        self.engine.jog(joint, direction * self.steps.joint_deg)
        self.deadman.pressed(f"jog {joint} {direction}")

    def jog_cartesian(self, x: int, y: int, z: int) -> None:
        step = self.steps.cartesian_mm
        self.engine.jog_cartesian(x * step, y * step, z * step)
        self.deadman.pressed(f"tip {x} {y} {z}")

    def _end_held_jog(self) -> None:
        if self.engine.state.moving:
            self.engine.halt("keyboard")

    def toggle_listening(self) -> None:
        order = ("off", "on", "push_to_talk")
        current = self.engine.state.listening
        mode = order[(order.index(current) + 1) % len(order)] if current in order else "on"
        self.set_listening(mode)

    def set_listening(self, mode: str) -> None:
        if self.voice_training and mode != "off":
            self.notify("voice training: listening stays off until the training screen is closed (escape)",
                        severity="warning", timeout=3)
            return
        self.run_worker(self.engine.set_listening(mode), group="listening", exclusive=True)

    def use_voice_profile(self, name: str) -> None:
        """Switch the recognizer to a trained voice profile ("" the base model) without a restart."""
        async def switch() -> None:
            what = f"voice profile {name!r}" if name else "the base model"
            self.notify(f"loading {what}…", timeout=2)
            if await self.engine.use_voice_profile(name) is None:
                self.notify(f"recognizing with {what}", timeout=3)

        self.run_worker(switch(), group="voice-profile", exclusive=True)

    def toggle_talking(self) -> None:
        self._talking = not self._talking
        self.engine.push_to_talk(self._talking)
        self.notify("talk now…" if self._talking else "push-to-talk released", timeout=2)

    def toggle_link(self) -> None:
        if self.engine.state.link.up:
            self.run_worker(self.engine.disconnect(), group="link", exclusive=True)
        else:
            self.connect(None)

    def connect(self, port: str | None) -> None:
        self.run_worker(self.engine.connect(port), group="link", exclusive=True)

    def play_next_demo(self) -> None:
        if not self.demo_clips:
            return
        clip = self.demo_clips[self._demo_next % len(self.demo_clips)]
        self._demo_next += 1
        self.run_worker(self._play_demo([clip]), group="demo", exclusive=True)

    def play_demo_clip(self, clip: Path) -> None:
        self.run_worker(self._play_demo([clip]), group="demo", exclusive=True)

    async def _play_demo(self, clips: Iterable[Path]) -> None:
        for clip in clips:
            ok = await self.engine.play_wav(clip)
            if not ok:
                self.notify(f"demo clip {clip.name} could not be played (see the log)", severity="warning")
                return
        await self.engine.wait_idle()  # the last clip's command has run: the arm is the operator's again
        self._dirty = True
        self._repaint()  # the panels show the final pose in the same frame as the notice
        self.notify("demo finished (press n to play a sample command again)")

    def open_pose_editor(self) -> None:
        if not isinstance(self.screen, PoseEditor):
            self.push_screen(PoseEditor())

    def open_training(self, name: str | None = None, **options: Any) -> None:
        """The "Train my voice" screen for profile ``name`` (default: [voice] profile, else the login name);
        ``options`` go to TrainingScreen (count, no_speech_s, device)."""
        from console.voice.enrollment_session import default_name

        if isinstance(self.screen, TrainingScreen):
            return
        if not self.engine_started:  # its start-up may still switch listening on, under the training
            self.notify("voice training: wait until the engine has started", severity="warning", timeout=3)
            return
        voice = getattr(self.config, "voice", None)
        self.workers.cancel_group(self, "demo")  # no demo clip plays into a training session
        self.push_screen(TrainingScreen(name or default_name(getattr(voice, "profile", "") or ""), **options))

    def open_calibration(self, joints: list[str] | None = None) -> None:
        """The guided calibration screen (``joints``: only these, default all); once the engine is up."""
        if isinstance(self.screen, CalibrationScreen):
            return
        if not self.engine_started:
            self.notify("calibration: wait until the engine has started", severity="warning", timeout=3)
            return
        if self.engine.replay is not None:  # no servo to move: say why instead of a screen that cannot work
            self.notify(f"calibration: {self.engine.motion_refusal()}", severity="warning", timeout=3)
            return
        self.workers.cancel_group(self, "demo")  # no demo clip plays into a calibration
        self.push_screen(CalibrationScreen(joints))

    def open_port_chooser(self) -> None:
        def chosen(port: str | None | bool) -> None:
            if port is not False:
                self.connect(port)  # None = the simulated arm

        self.push_screen(PortChooser(), chosen)

    def _open_confirmation(self, event: Any) -> None:
        if self._confirm_open:
            return
        self._confirm_open = True

        def answered(yes: bool | None) -> None:
            self._confirm_open = False
            if yes:
                self.engine.confirm()
            elif yes is False:
                self.engine.cancel()

        self.push_screen(ConfirmScreen(str(event.data.get("reason", "")),
                                       float(event.data.get("timeout_s", 10.0))), answered)
