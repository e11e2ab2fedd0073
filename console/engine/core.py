"""The engine: one asyncio orchestrator that owns the console's tasks and its one ArmState.

Data flows one way (DESIGN.md section 1): audio -> recognizer -> intents -> planner -> executor -> link,
and every step publishes an Event. The TUI, the headless printer and the tests are all just listeners;
the engine imports no UI. ``Engine`` is the facade: its public methods are the whole interface the TUI and
the headless runner use (``console.engine.api.EngineAPI``); the work is done by its parts:

* ``StatePublisher`` (reporting.py): events, refusals, errors, spoken replies, the ArmState;
* ``LinkSupervisor`` (link_supervisor.py): the arm's link, the simulated arm, link state and statistics;
* ``MotionControl`` (motion_control.py): the one motion at a time, stops, where the arm is afterwards;
* ``Dispatcher`` (dispatch.py): the command queue, key take-over, confirmations, planning, recording;
* ``VoicePipeline`` (voice.py): microphone and files through the recognizer process; ``VoiceControls``
  (voice_control.py, a mixin of the facade): listening modes and what the pipeline reports.

Threads and the loop. Everything that decides runs on one asyncio loop. Blocking work runs in threads:
the recognizer's pipes, the serial I/O (inside ArmLink), the setpoint streamer (every motion's frames) and
the simulated arm's start-up (``asyncio.to_thread``). Nothing here blocks the loop.

Safety decisions (documented in docs/engine.md):
* **Emergency stop** (key, "emergency stop" / the stop word heard in *any* recognizer result, partials
  included) bypasses every queue: the executor and the link stop at once, queued commands are dropped, and
  the engine *latches*: no motion is accepted until ``resume()``.
* **Plain "stop"** halts the current motion where it is (hold) and drops queued voice commands, but does
  not latch: the next command is accepted. It is the everyday "that's enough"; e-stop is "something is
  wrong".
* A **key press** overrides a voice or script motion in progress (see dispatch.py).
* Every refusal (link down, e-stopped, not understood, out of reach, ...) is a ``rejected`` or ``error``
  event with a reason. Nothing moves on input the parser did not turn into an Intent.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from console.arm import motion, safety
from console.arm.model import FRAME_US, ArmModel
from console.arm.poses import PoseStore, default_path
from console.config import Config
from console.engine import conversation
from console.engine.calibration import CalibrationControls
from console.engine.commands import CANCEL_WORDS, CONFIRM_WORDS
from console.engine.dispatch import ConfirmPolicy, Dispatcher, Refused
from console.engine.link_supervisor import LinkSupervisor
from console.engine.motion_control import MotionControl
from console.engine.recording import SequenceRecording
from console.engine.reporting import StatePublisher
from console.engine.voice_control import VoiceControls
from console.errors import UserError
from console.events import Event, EventBus
from console.link import protocol
from console.session.recorder import start_recorder
from console.state import JOINTS, ArmState
from console.voice.grammar import load_grammar
from console.voice.interpreter import Interpreter

log = logging.getLogger(__name__)

__all__ = ["ArmState", "Engine", "Event", "Refused"]

SERVO_FRAME_S = FRAME_US / 1e6  # the firmware's servo frame (the PWM period): what SLEW_CFG limits count in


class Engine(VoiceControls, CalibrationControls):
    """The orchestrator. Create it, ``subscribe`` listeners, ``await start()``, act, ``await shutdown()``.

    ``port``: a serial port or pyserial URL for a real board (overrides the config). ``sim``: start the
    simulated arm (firmware/build/armsim) and connect to it; ``None`` means "simulate when no port is
    configured", the default no-hardware mode. ``sim_port``: a simulated arm someone else runs (``armconsole
    sim``, ``armconsole serve --sim``, which shares one arm between its browser consoles): connect to that
    pty and treat it as the simulated arm (its stall deadline, the panel says so), without starting one.
    ``wav_files``/``script`` are remembered for the headless runner (``console.headless``), which drives
    them through ``play_wav`` and ``execute``.
    """

    def __init__(
        self,
        config: Config | None = None,
        *,
        port: str | None = None,
        sim: bool | None = None,
        wav_files: Iterable[str | Path] = (),
        script: str | Path | None = None,
        listen: str | None = None,
        interactive: bool = True,
        sim_options: dict[str, Any] | None = None,
        sim_port: str | None = None,
    ) -> None:
        self.config = config if config is not None else Config()
        self.port = sim_port or port or self.config.link.port or None
        self.sim = False if sim_port else (self.port is None) if sim is None else bool(sim)
        if self.sim and port is None:
            self.port = None
        self.wav_files = tuple(Path(p) for p in wav_files)
        self.script = Path(script) if script else None
        # None: the config's [voice] listen ("on" by default). The TUI passes None (a console at a desk
        # listens); headless runs pass "off" unless --listen says otherwise (a script on a server must not
        # open a microphone or obey room noise). See docs/engine.md.
        self.listen_mode = listen if listen is not None else self.config.voice.listen
        self._interactive = interactive  # False in headless runs: no spoken replies on "auto"
        self._state = ArmState()
        self.loop: asyncio.AbstractEventLoop | None = None
        self._started = False
        self._stopping = False

        # Parts; the pure ones (model, limits, grammar, poses) are built by prepare().
        self.model: ArmModel | None = None
        self.limits: motion.MotionLimits | None = None
        self.grammar: Any = None
        self._phrasebook: dict[str, list[str]] | None = None
        self.interpreter = Interpreter(None)  # until prepare(): no grammar, only the built-in stop words act
        self.poses: PoseStore | None = None
        self.publisher = StatePublisher(self._state, EventBus())
        self._links = LinkSupervisor(self.config, self._state, emit=self.emit, fail=self.fail,
                                     on_lost=self._on_link_lost, on_motion_fault=self._on_motion_fault,
                                     on_resumed=self._on_link_resumed, sim_options=sim_options,
                                     shared_sim=sim_port)
        self.motion = MotionControl(self.publisher, self._links, 1.0 / self.config.link.stream_hz,
                                    on_motion_end=self._on_motion_end)
        self.dispatcher = Dispatcher(self)
        self.voice: Any = None  # console.engine.voice.VoicePipeline, once voice was asked for
        self.session: Any = None  # console.session.recorder.SessionRecorder while this run is recorded
        self.replay: Any = None  # a live engine is no replay (EngineAPI.replay)
        self._tasks: list[asyncio.Task[Any]] = []
        self._unrecord: Callable[[], None] | None = None

    # ------------------------------------------------------------------ listeners and state

    def subscribe(self, callback: Callable[[Event], None]) -> Callable[[], None]:
        """Call ``callback(event)`` on the engine's loop for every event; returns an unsubscribe function."""
        return self.publisher.bus.subscribe(callback)

    @property
    def state(self) -> ArmState:
        return self._state

    @property
    def link(self) -> Any:
        return self._links.link

    @property
    def sim_arm(self) -> Any:
        """The running SimArm when simulating (tests compare its report with our state), else None."""
        return self._links.sim_arm

    @property
    def confirm_timeout_s(self) -> float:
        """A plan waiting for yes/cancel is cancelled after this long."""
        return self.dispatcher.confirm_timeout_s

    @confirm_timeout_s.setter
    def confirm_timeout_s(self, seconds: float) -> None:
        self.dispatcher.confirm_timeout_s = float(seconds)

    def emit(self, type_: str, **data: Any) -> Event:
        return self.publisher.emit(type_, **data)

    def reject(self, text: str, reason: str, source: str) -> None:
        """Refuse a command with the reason: a `rejected` event, shown and (where replies are on) spoken."""
        self.publisher.reject(text, reason, source)

    def fail(self, message: str) -> None:
        """Report an error the operator must know about (an `error` event, kept in ``state.errors``)."""
        self.publisher.fail(message)

    def say(self, text: str) -> None:
        """Speak a reply, where spoken replies are on."""
        self.publisher.say(text)

    def phrasebook(self) -> dict[str, list[str]]:
        """Example sentences by intent, shortest first: what "what can you do" and the help screen list."""
        if self._phrasebook is None and self.grammar is not None:
            self._phrasebook = conversation.phrasebook(self.grammar)  # the grammar is fixed once prepared
        return self._phrasebook or {}

    def reply(self, text: str, topic: str, **details: Any) -> None:
        """Answer a question in words: on screen, in the log (a ``reply`` event) and spoken."""
        self.publisher.reply(text, topic, **details)

    def motion_refusal(self) -> str | None:
        """Why motion is refused right now (e-stopped, no link, ...), or None when the arm may move."""
        return self.motion.refusal()

    def check_pose(self, joints: list[float]) -> list[str]:
        """Problems with a joint vector (limits, table), from the core's safety checks; empty = safe."""
        if self.model is None:
            return ["the arm model is not loaded"]
        return list(safety.check_joints(self.model, list(joints)))

    # ------------------------------------------------------------------ life cycle

    async def start(self) -> None:
        """Build the parts, connect the link (starting the simulated arm by default), start voice."""
        if self._started:
            return
        self.loop = self.publisher.loop = asyncio.get_running_loop()
        self._stopping = self.motion.closing = False
        if self.session is None:  # first of all, so that the log holds everything this run reports
            self.session = await start_recorder(self.config, port=self.port, sim=self.sim, report=self.fail)
            self._unrecord = self.subscribe(self.session) if self.session is not None else None
        self.prepare()
        self._started = True
        self._tasks.append(self.dispatcher.start())
        self._tasks.append(asyncio.create_task(self._links.monitor(), name="engine-link-monitor"))
        await self.connect(self.port)
        self._start_speaker()
        await self.set_listening(self.listen_mode)
        self.publisher.publish(now=True)

    async def shutdown(self) -> None:
        """Leave the arm safe and release everything: stop motion, hold, limp if configured, close the sim.

        Safe to call twice and from a signal handler's task.
        """
        if self._stopping or not self._started:
            return
        self._stopping = self.motion.closing = True
        self.dispatcher.drop_queued("the console is shutting down")
        was_moving = self.motion.moving
        await self.motion.halt()
        if was_moving:
            self.emit("stopped", source="shutdown")
        self.dispatcher.answer(False)
        if self.voice is not None:
            await self.voice.close()
            self.voice = None
        await self._close_link(limp=self.config.link.limp_on_exit)
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks.clear()
        speaker = self.publisher.speaker
        if speaker is not None:
            with contextlib.suppress(Exception):
                speaker.close()
        if self.session is not None:
            if self._unrecord is not None:
                self._unrecord()
            await asyncio.to_thread(self.session.close)
            self.session = None
        self._started = False

    def prepare(self) -> None:
        """Build the pure parts (arm model, limits, grammar, pose store) without opening anything.

        ``start()`` calls it; a view of a never-started engine (screenshots) may call it alone. A broken
        grammar or pose file is reported and the engine goes on (keys still work). Done once.
        """
        if self.model is not None:
            return
        self.model = ArmModel.from_config(self.config)
        self.publisher.model = self.motion.model = self.model
        home = tuple(float(v) for v in self.model.home)
        self._state.targets = home
        self._state.speed_percent = int(round(self.config.motion.speed_percent))
        self.publisher.show_pose(home)
        self.limits = self._make_limits()
        try:
            self.grammar = load_grammar([Path(p) for p in self.config.voice.grammar_files])
        except Exception as err:  # noqa: BLE001 - a bad grammar file: keys still work, commands are refused
            self.grammar = None
            self.fail(f"the command grammar is unavailable: {err}")
        self.interpreter = Interpreter(self.grammar, self.config.voice.min_confidence,
                                       confirm_amount_twins=self.config.voice.confirm_amount_twins)
        self.poses = PoseStore(default_path(self.config.poses.file or None), self.model)
        try:
            self.poses.load()
        except UserError as err:  # PoseFileError: the broken file was moved aside; say so
            self.fail(str(err))
        self.dispatcher.recording = SequenceRecording(self.poses)

    def _make_limits(self) -> motion.MotionLimits:
        scale = max(0.01, min(1.0, self._state.speed_percent / 100.0))
        return motion.MotionLimits.from_config(self.config.motion).with_scale(scale)

    def _start_speaker(self) -> None:
        """Spoken replies (console.voice.speech_out): never in headless runs; the Speaker decides the rest
        ([speech] enabled: auto is off over SSH; a missing synthesizer turns it off with a reason)."""
        if not self._interactive:
            return
        try:
            from console.voice.speech_out import Speaker
        except ImportError:
            return
        speaker = Speaker(self.config, on_change=self._on_speaking_threadsafe)
        if speaker.enabled:
            self.publisher.speaker = speaker
        else:
            log.info("no spoken replies: %s", speaker.reason)

    def _on_speaking_threadsafe(self, speaking: bool) -> None:
        """The speaker's worker thread says it started/stopped talking: mute the microphone meanwhile,
        so the console never hears (and obeys) itself."""
        if self.loop is not None and not self.loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self.loop.call_soon_threadsafe(self._set_muted, speaking)

    def _set_muted(self, muted: bool) -> None:
        if self.voice is not None:
            self.voice.set_muted(muted)

    def spawn(self, coro: Any) -> asyncio.Task[Any]:
        """A background task the engine owns: cancelled at shutdown(), and a crash in it is an `error` event."""
        task = asyncio.create_task(coro)
        self._tasks.append(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[Any]) -> None:
        if task in self._tasks and not self._stopping:
            self._tasks.remove(task)
        if not task.cancelled() and task.exception() is not None:
            err = task.exception()
            log.error("engine task %s failed", task.get_name(), exc_info=err)
            self.fail(f"internal error in {task.get_name()}: {err}")

    # ------------------------------------------------------------------ link

    async def connect(self, port: str | None = None) -> bool:
        """Connect to ``port`` (a real board), or start and connect the simulated arm when none is given.

        Returns True when the link runs (it is up, or keeps trying to reconnect by itself); False when the
        port could not be opened at all. Failures are ``error`` events with the reason.
        """
        self.motion.detach()
        if not await self._links.open(port or self.port, simulate=self.sim, slew_us_per_frame=self._slew_limits()):
            return False
        self.motion.attach()
        if self._links.up:
            await self.motion.adopt_board_pose()
        return True

    def _slew_limits(self) -> tuple[int, ...]:
        """The firmware's per-channel speed ceiling (SLEW_CFG) from each joint's configured top speed (not the
        speed setting) and its calibration, so a replayed backlog can never outrun a servo."""
        assert self.model is not None
        top = motion.MotionLimits.from_config(self.config.motion).max_speed_deg_s
        us_per_deg, deg_s = [1.0] * len(JOINTS), [math.inf] * len(JOINTS)
        for spec, speed in zip(self.model.joints, top):
            us_per_deg[spec.channel], deg_s[spec.channel] = spec.servo.us_per_deg, float(speed)
        return protocol.slew_us_per_frame(us_per_deg, deg_s, frame_s=SERVO_FRAME_S)

    async def disconnect(self) -> None:
        """Stop motion, hold, and close the link (the simulated arm too). Motion is refused until connect()."""
        self.dispatcher.drop_queued("disconnected")
        await self.motion.halt()
        await self._close_link(limp=False)
        self._links.poll(force=True)

    async def _close_link(self, *, limp: bool) -> None:
        self.motion.detach()
        await self._links.close(limp=limp)

    def _on_link_lost(self) -> None:
        """The link went down: a motion in progress cannot go on (the firmware's watchdog holds the arm)."""
        if self.motion.moving:
            self.fail("link lost: the motion in progress was stopped")
            self.dispatcher.drop_queued("link lost")
            self.spawn(self.motion.halt())

    def _on_motion_fault(self, reason: str) -> None:
        """The board cannot be doing what it was told (it stalled, or refused a motion frame): the motion
        in progress fails with that reason, and the commands queued behind it are dropped (they were said
        for an arm that was moving)."""
        self.fail(reason)
        if self.motion.moving:
            self.motion.fail(reason)
            self.dispatcher.drop_queued(reason)

    def _on_link_resumed(self) -> None:
        """A stalled board answers again: read where it holds, so the next motion is planned from there."""
        self.spawn(self.motion.resync_after_stop())

    # ------------------------------------------------------------------ text and intents

    def submit_text(self, text: str, source: str = "keyboard", confidence: float | None = None) -> asyncio.Future[bool]:
        """Treat ``text`` as a spoken command. Returns a future: True once it was executed, False if refused.

        The stop words act before parsing; control intents (stop, resume, speed, yes/cancel, ...) act at
        once; motion intents wait their turn behind the motion in progress.
        """
        return self.dispatcher.submit_text(text, source, confidence)

    async def execute(self, text: str, source: str = "script") -> bool:
        """Submit ``text`` and wait until it has been executed (motion finished) or refused."""
        return await self.submit_text(text, source)

    # ------------------------------------------------------------------ stop, e-stop, resume, confirm

    def emergency_stop(self, source: str = "keyboard", **detail: Any) -> None:
        """Stop now, from any source, bypassing every queue; motion stays refused until resume().

        ``detail`` goes into the `estop` event (the voice path adds the words heard and the latency).
        """
        self.motion.hard_stop()
        speaker = self.publisher.speaker
        if speaker is not None:
            with contextlib.suppress(Exception):
                speaker.interrupt()
        first = not self._state.estopped
        self._state.estopped = True
        self.dispatcher.drop_queued("emergency stop")
        self.dispatcher.answer(False)
        if first:
            self.emit("estop", source=source, **detail)
        self.publisher.publish()
        self.spawn(self.motion.resync_after_stop())

    def halt(self, source: str = "keyboard", **detail: Any) -> None:
        """Plain "stop": hold where the arm is, drop queued commands, do not latch."""
        self.motion.hard_stop()
        self.dispatcher.drop_queued("stopped")
        self.emit("stopped", source=source, **detail)
        self.publisher.publish()
        self.spawn(self.motion.resync_after_stop())

    def resume(self, source: str = "keyboard") -> bool:
        """Clear the e-stop latch so motion is accepted again (the arm stays where it is)."""
        if not self._state.estopped:
            self.reject("resume", "not emergency-stopped: nothing to resume", source)
            return False
        self._state.estopped = False
        self.emit("resume", source=source)
        self.publisher.publish()
        return True

    @property
    def awaiting_answer(self) -> bool:
        """A plan is waiting for the operator's yes or cancel."""
        return self.dispatcher.pending is not None

    def confirm(self, by: str = "operator") -> bool:
        """Answer yes to the pending confirmation; False (nothing done) when there is none."""
        return self.dispatcher.answer(True, by)

    def cancel(self, by: str = "operator") -> bool:
        """Answer no to the pending confirmation; False (nothing done) when there is none."""
        return self.dispatcher.answer(False, by)

    def answer_in(self, text: str) -> bool | None:
        """Is this line a yes (True), a cancel (False), or neither (None)? Read by the one interpreter."""
        heard = self.interpreter.typed(text)
        if heard.intent is None or heard.stop is not None:
            return None
        if heard.intent.name in CONFIRM_WORDS:
            return True
        return False if heard.intent.name in CANCEL_WORDS else None

    @property
    def confirm_policy(self) -> ConfirmPolicy:
        """Who answers a confirmation nobody answered as it was asked (see ConfirmPolicy)."""
        return self.dispatcher.confirm_policy

    @confirm_policy.setter
    def confirm_policy(self, policy: ConfirmPolicy | str) -> None:
        self.dispatcher.confirm_policy = ConfirmPolicy(policy)

    # ------------------------------------------------------------------ keyboard actions

    def jog(self, joint: str, delta_deg: float) -> asyncio.Future[bool]:
        """Move one joint by ``delta_deg``. Presses while a jog runs move its target (hold-to-jog).

        The future resolves when the jog (with every press that joined it) arrived, or False if halted.
        """
        return self.dispatcher.jog(joint, delta_deg)

    def jog_cartesian(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> asyncio.Future[bool]:
        """Move the fingertip in a straight line by (dx, dy, dz) mm, keeping pitch and roll (hold-to-jog:
        presses while it moves extend its target). A target the arm cannot reach is refused up front."""
        return self.dispatcher.jog_cartesian(dx, dy, dz)

    def gripper(self, action: str) -> asyncio.Future[bool]:
        return self.dispatcher.key_intent(f"{action} the gripper", "gripper", {"action": action})

    def undo(self) -> asyncio.Future[bool]:
        """Back to the pose before the last motion (as the voice command "undo": checked, and it may ask)."""
        return self.dispatcher.key_intent("undo", "undo", {})

    def home(self) -> asyncio.Future[bool]:
        return self.dispatcher.key_intent("go home", "action", {"name": "home"})

    def goto_pose(self, name: str) -> asyncio.Future[bool]:
        return self.dispatcher.key_intent(f"go to {name}", "goto_pose", {"pose": name})

    def save_pose(self, name: str, source: str = "keyboard") -> bool:
        """Save the current commanded joints under ``name`` in the pose file."""
        return self.dispatcher.save_pose(name, source)

    def set_speed(self, percent: int, source: str = "keyboard") -> bool:
        if not 5 <= int(percent) <= 100:
            self.reject(f"speed {percent}", "speed must be between 5 and 100 percent", source)
            return False
        self._state.speed_percent = int(percent)
        self.limits = self._make_limits()
        self.emit("speed", percent=self._state.speed_percent)
        self.publisher.publish()
        return True

    # ------------------------------------------------------------------ sequences: recording, playback

    def start_recording(self, name: str, live: bool = False) -> bool:
        """Start recording the sequence ``name``: step by step (``record_step``), or ``live`` from every move."""
        action = "live" if live else "start"
        return self.dispatcher.record(action, name, f"record sequence {name}", "keyboard") is not None

    def record_step(self) -> bool:
        """Add the current pose to the recording as its next step."""
        return self.dispatcher.record("step", "", "add step", "keyboard") is not None

    def stop_recording(self) -> bool:
        """Save the recording as a sequence in the pose file (it stays open if it cannot be saved)."""
        return self.dispatcher.record("stop", "", "save the sequence", "keyboard") is not None

    def cancel_recording(self) -> bool:
        return self.dispatcher.record("cancel", "", "cancel the recording", "keyboard") is not None

    def play_sequence(self, name: str, loops: int = 1) -> asyncio.Future[bool]:
        """Play a saved sequence ``loops`` times (0: until stopped) at the current speed; a key action."""
        slots = {"sequence": name, "loops": int(loops)}
        return self.dispatcher.key_intent(f"play sequence {name}", "play_sequence", slots)

    def _on_motion_end(self) -> None:
        self.dispatcher.sample_recording()

    # ------------------------------------------------------------------ waiting

    async def wait_idle(self) -> None:
        """Wait until no command is queued and no motion is running."""
        await self.dispatcher.wait_idle()
