"""The engine: one asyncio orchestrator that owns the console's tasks and its one ArmState.

Data flows one way (DESIGN.md section 1): audio -> recognizer -> intents -> planner -> executor -> link,
and every step publishes an Event. The TUI, the headless printer and the tests are all just listeners;
the engine imports no UI.

Threads and the loop. Everything that decides runs on one asyncio loop. Blocking work runs in threads:
the recognizer (``console.engine.voice.VoicePipeline``: a bounded queue of audio in, ``call_soon_threadsafe`` out, partial
results coalesced to the latest), the serial I/O (inside ArmLink) and the simulated arm's start-up
(``asyncio.to_thread``). Nothing here blocks the loop.

Safety decisions (documented in docs/engine.md):
* **Emergency stop** (key, "emergency stop" / the stop word heard in *any* recognizer result, partials
  included) bypasses every queue: ``executor.stop()`` and ``link.stop()`` run at once, queued commands
  are dropped, and the engine *latches*: no motion is accepted until ``resume()``.
* **Plain "stop"** halts the current motion where it is (hold) and drops queued voice commands, but does
  not latch: the next command is accepted. It is the everyday "that's enough"; e-stop is "something is
  wrong".
* A **key press** (jog, gripper, home, go to pose) overrides a voice or script motion in progress: that
  motion is stopped, the queued voice commands are dropped (each with a ``rejected`` event), then the key
  acts.
* Every refusal (link down, e-stopped, not understood, out of reach, ...) is a ``rejected`` or ``error``
  event with a reason. Nothing moves on input the parser did not turn into an Intent.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from console.arm import kinematics, motion, safety, servo
from console.arm.model import ArmModel
from console.arm.planner import Plan, PlanContext
from console.arm.planner import plan as plan_intent
from console.arm.poses import PoseStore, default_path
from console.config import Config
from console.engine.commands import IMMEDIATE_INTENTS, act_now
from console.engine.jog import JogTracker, TipTracker
from console.engine.link_supervisor import LinkSupervisor
from console.engine.recording import RecordingError, SequenceRecording
from console.errors import UserError
from console.events import Event, EventBus
from console.execution import Executor, Progress
from console.state import JOINTS, ArmState, TipState
from console.voice import intents
from console.voice.grammar import load_grammar

log = logging.getLogger(__name__)

__all__ = ["ArmState", "Engine", "Event", "Refused"]

STATE_EVENT_PERIOD_S = 0.1  # `state` events are coalesced to 10 Hz during motion (frames go out at 50 Hz)
CONFIRM_TIMEOUT_S = 10.0  # a plan that needs confirmation is cancelled after this long without an answer
COMMAND_QUEUE_LIMIT = 8  # queued voice/script commands; more than this and the operator is told "busy"

LISTEN_MODES = ("on", "off", "push_to_talk")


class Refused(Exception):
    """An action that does not apply right now; ``str()`` is the reason shown to the operator."""


@dataclass
class _Command:
    """One voice/script/keyboard command on its way to the arm."""

    text: str
    source: str
    intent: Any
    done: asyncio.Future[bool]


@dataclass
class _Pending:
    """A plan waiting for the operator's yes/cancel."""

    reason: str
    answer: asyncio.Future[bool]
    timeout_s: float


class Engine:
    """The orchestrator. Create it, ``subscribe`` listeners, ``await start()``, act, ``await stop()``.

    ``port``: a serial port or pyserial URL for a real board (overrides the config). ``sim``: start the
    simulated arm (firmware/build/armsim) and connect to it; ``None`` means "simulate when no port is
    configured", the default no-hardware mode. ``wav_files``/``script`` are remembered for the headless
    runner (``console.headless``), which drives them through ``play_wav`` and ``execute``.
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
    ) -> None:
        self.config = config if config is not None else Config()
        self.port = port or self.config.link.port or None
        self.sim = (self.port is None) if sim is None else bool(sim)
        if self.sim and port is None:
            self.port = None
        self.wav_files = tuple(Path(p) for p in wav_files)
        self.script = Path(script) if script else None
        # None: the config's [voice] listen ("on" by default). The TUI passes None (a console at a desk
        # listens); headless runs pass "off" unless --listen says otherwise (a script on a server must not
        # open a microphone or obey room noise). See docs/engine.md.
        self._listen_mode = listen if listen is not None else self.config.voice.listen
        self._interactive = interactive  # False in headless runs: no spoken replies on "auto"
        self._bus = EventBus()
        self._state = ArmState()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._started = False
        self._stopping = False

        # Parts, created in start().
        self.model: Any = None
        self.limits: Any = None
        self.grammar: Any = None
        self._poses: Any = None
        self._recording: SequenceRecording | None = None
        self._links = LinkSupervisor(
            self.config, self._state, emit=self.emit, fail=self._fail, on_frame=self._on_frame,
            on_lost=self._on_link_lost, sim_options=sim_options,
        )
        self._executor: Executor | None = None
        self._voice: Any = None
        self._speaker: Any = None

        self._queue: asyncio.Queue[_Command] | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._motion: asyncio.Task[bool] | None = None
        self._motion_source: str | None = None  # "voice" | "script" | "keyboard" | "jog" | "jog_tip"
        self._jog_tracker: Any = None
        self._jog_waiters: list[asyncio.Future[bool]] = []
        self._pending: _Pending | None = None
        self._state_flush: asyncio.TimerHandle | None = None
        self.confirm_timeout_s = CONFIRM_TIMEOUT_S  # a plan waiting for yes/cancel is cancelled after this

    # ------------------------------------------------------------------ listeners and state

    def subscribe(self, callback: Callable[[Event], None]) -> Callable[[], None]:
        """Call ``callback(event)`` on the engine's loop for every event; returns an unsubscribe function."""
        return self._bus.subscribe(callback)

    @property
    def state(self) -> ArmState:
        return self._state

    @property
    def poses(self) -> Any:
        """The PoseStore (console.arm.poses) the pose editor edits; None until start()."""
        return self._poses

    @property
    def link(self) -> Any:
        return self._links.link

    @property
    def sim_arm(self) -> Any:
        """The running SimArm when simulating (tests compare its report with our state), else None."""
        return self._links.sim_arm

    def emit(self, type_: str, **data: Any) -> Event:
        event = Event(type_, time.monotonic(), data)
        self._bus.publish(event)
        return event

    # ------------------------------------------------------------------ life cycle

    async def start(self) -> None:
        """Build the parts, connect the link (starting the simulated arm by default), start voice."""
        if self._started:
            return
        self._loop = asyncio.get_running_loop()
        self._stopping = False
        self._queue = asyncio.Queue(maxsize=COMMAND_QUEUE_LIMIT)
        self._build_core()
        self._started = True
        self._tasks.append(asyncio.create_task(self._command_worker(), name="engine-commands"))
        self._tasks.append(asyncio.create_task(self._links.monitor(), name="engine-link-monitor"))
        await self.connect(self.port)
        self._start_speaker()
        await self.set_listening(self._listen_mode)
        self._publish_state(now=True)

    async def stop(self) -> None:
        """Leave the arm safe and release everything: stop motion, hold, limp if configured, close the sim.

        Safe to call twice and from a signal handler's task.
        """
        if self._stopping or not self._started:
            return
        self._stopping = True
        self._drop_queued("the console is shutting down")
        was_moving = self._motion is not None and not self._motion.done()
        await self._halt_motion()
        if was_moving:
            self.emit("stopped", source="shutdown")
        if self._pending is not None and not self._pending.answer.done():
            self._pending.answer.set_result(False)
        if self._voice is not None:
            await self._voice.close()
            self._voice = None
        await self._close_link(limp=self.config.link.limp_on_exit)
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks.clear()
        if self._speaker is not None:
            with contextlib.suppress(Exception):
                self._speaker.close()
        self._started = False

    def _build_core(self) -> None:
        """The pure parts: arm model, limits, grammar, pose store. A broken grammar or pose file is reported
        and the engine goes on (keys still work)."""
        self.model = ArmModel.from_config(self.config)
        home = tuple(float(v) for v in self.model.home)
        self._state.joints = home
        self._state.targets = home
        self._state.speed_percent = int(round(self.config.motion.speed_percent))
        self._update_tip()
        self.limits = self._make_limits()
        try:
            extra = [Path(p) for p in self.config.voice.grammar_files]
            self.grammar = load_grammar(extra)
        except Exception as err:  # noqa: BLE001 - a bad grammar file: keys still work, commands are refused
            self.grammar = None
            self._fail(f"the command grammar is unavailable: {err}")
        self._poses = PoseStore(default_path(self.config.poses.file or None), self.model)
        try:
            self._poses.load()
        except UserError as err:  # PoseFileError: the broken file was moved aside; say so
            self._fail(str(err))
        self._recording = SequenceRecording(self._poses)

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
            self._speaker = speaker
        else:
            log.info("no spoken replies: %s", speaker.reason)

    def _on_speaking_threadsafe(self, speaking: bool) -> None:
        """The speaker's worker thread says it started/stopped talking: mute the microphone meanwhile,
        so the console never hears (and obeys) itself."""
        if self._loop is not None and not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(self._set_muted, speaking)

    def _set_muted(self, muted: bool) -> None:
        if self._voice is not None:
            self._voice.set_muted(muted)

    # ------------------------------------------------------------------ link

    async def connect(self, port: str | None = None) -> bool:
        """Connect to ``port`` (a real board), or start and connect the simulated arm when none is given.

        Returns True when the link runs (it is up, or keeps trying to reconnect by itself); False when the
        port could not be opened at all. Failures are ``error`` events with the reason.
        """
        self._executor = None
        if not await self._links.open(port or self.port, simulate=self.sim):
            return False
        assert self._links.tapped is not None
        self._executor = Executor(self._links.tapped, self.model, frame_s=self._frame_s())
        if self._links.up:
            await self._adopt_board_pose()
        return True

    async def _resync_after_stop(self) -> None:
        """After a stop the board holds where its interpolation was, a little short of the last setpoint:
        read that back so the state (and the next motion's start) is where the arm really is."""
        await asyncio.sleep(0.05)
        if self._links.link is None or self._state.moving or self._stopping:
            return
        await self._adopt_board_pose()
        self._publish_state(now=True)

    async def _adopt_board_pose(self) -> None:
        """Start from where the board says the servos are, so the first move does not assume a pose.

        A board whose outputs are off (0 us: limp, never started) tells nothing: then the model's home
        pose is assumed and the first motion starts from it.
        """
        pulses = await self._links.board_pulses(timeout=1.0)
        if pulses is None or len(pulses) != len(JOINTS) or not all(pulses):
            return
        joints = tuple(float(v) for v in servo.pulses_to_joints(self.model, pulses))
        if self._state.moving:
            return  # a new motion started meanwhile: it owns the picture now
        if self._check_in_limits(joints):
            self._state.joints = self._state.targets = joints
            self._state.pulses_us = servo.pulses_by_joint(self.model, pulses)
            self._update_tip(pulses_known=True)

    def _check_in_limits(self, joints: tuple[float, ...]) -> bool:
        return all(spec.contains(angle, 0.5) for spec, angle in zip(self.model.joints, joints))

    async def disconnect(self) -> None:
        """Stop motion, hold, and close the link (the simulated arm too). Motion is refused until connect()."""
        self._drop_queued("disconnected")
        await self._halt_motion()
        await self._close_link(limp=False)
        self._links.poll(force=True)

    async def _close_link(self, *, limp: bool) -> None:
        self._executor = None
        await self._links.close(limp=limp)

    def _on_link_lost(self) -> None:
        """The link went down: a motion in progress cannot go on (the firmware's watchdog holds the arm)."""
        if self._motion is not None and not self._motion.done():
            self._fail("link lost: the motion in progress was stopped")
            self._drop_queued("link lost")
            self._spawn(self._halt_motion())

    # ------------------------------------------------------------------ text and intents

    def submit_text(self, text: str, source: str = "keyboard", confidence: float | None = None) -> asyncio.Future[bool]:
        """Treat ``text`` as a spoken command. Returns a future: True once it was executed, False if refused.

        The stop words act before parsing; control intents (stop, resume, speed, yes/cancel, ...) act at
        once; motion intents wait their turn behind the motion in progress.
        """
        done: asyncio.Future[bool] = self._future()
        text = text.strip()
        if not text:
            done.set_result(False)
            return done
        word = self._stop_word(text)
        if word == "emergency_stop":
            self.emergency_stop(source)
            done.set_result(True)
            return done
        result = self._parse(text, 1.0 if confidence is None else float(confidence))
        understood = isinstance(result, intents.Intent)
        if word == "stop" and not (understood and result.name == "stop") and (self._state.moving or not self._queue_empty()):
            # A stop word anywhere halts, whatever the rest means ("stop listening", or not understood).
            self.halt(source)
        if not isinstance(result, intents.Intent):
            reason = result.reason if result is not None else "the command parser is not available"
            self._reject(text, reason, source)
            done.set_result(False)
            return done
        intent = result
        self._state.last_intent = {
            "name": intent.name,
            "slots": dict(intent.slots),
            "confidence": float(intent.confidence),
            "source": source,
            "text": text,
        }
        self.emit("intent", **self._state.last_intent)
        if intent.name in IMMEDIATE_INTENTS:
            ok = act_now(self, intent, source, text)
            done.set_result(ok)
            return done
        refusal = self._motion_refusal()
        if refusal:
            self._reject(text, refusal, source)
            done.set_result(False)
            return done
        if source == "keyboard" and intent.name == "record":
            done.set_result(self._record(intent, text, source) is not None)  # moves nothing: no need to preempt
            return done
        if source == "keyboard":
            self._spawn(self._preempt_then(_Command(text, source, intent, done)))
            return done
        assert self._queue is not None
        try:
            self._queue.put_nowait(_Command(text, source, intent, done))
        except asyncio.QueueFull:
            self._reject(text, "busy: too many commands are waiting; say stop or wait", source)
            done.set_result(False)
        return done

    async def execute(self, text: str, source: str = "script") -> bool:
        """Submit ``text`` and wait until it has been executed (motion finished) or refused."""
        return await self.submit_text(text, source)

    def _parse(self, text: str, confidence: float) -> Any:
        if self.grammar is None:
            return None  # reported at start-up: without a grammar no text is understood
        return intents.parse(text, self.grammar, confidence)

    def _stop_word(self, text: str) -> str | None:
        return intents.stop_word(text, self.grammar)

    # ------------------------------------------------------------------ stop, e-stop, resume, confirm

    def emergency_stop(self, source: str = "keyboard", **detail: Any) -> None:
        """Stop now, from any source, bypassing every queue; motion stays refused until resume().

        ``detail`` goes into the `estop` event (the voice path adds the words heard and the latency).
        """
        self._hard_stop()
        if self._speaker is not None:
            with contextlib.suppress(Exception):
                self._speaker.interrupt()
        first = not self._state.estopped
        self._state.estopped = True
        self._drop_queued("emergency stop")
        if self._pending is not None and not self._pending.answer.done():
            self._pending.answer.set_result(False)
        if first:
            self.emit("estop", source=source, **detail)
        self._publish_state()
        self._spawn(self._resync_after_stop())

    def halt(self, source: str = "keyboard", **detail: Any) -> None:
        """Plain "stop": hold where the arm is, drop queued commands, do not latch."""
        self._hard_stop()
        self._drop_queued("stopped")
        self.emit("stopped", source=source, **detail)
        self._publish_state()
        self._spawn(self._resync_after_stop())

    def resume(self, source: str = "keyboard") -> bool:
        """Clear the e-stop latch so motion is accepted again (the arm stays where it is)."""
        if not self._state.estopped:
            self._reject("resume", "not emergency-stopped: nothing to resume", source)
            return False
        self._state.estopped = False
        self.emit("resume", source=source)
        self._publish_state()
        return True

    def confirm(self) -> None:
        """Answer yes to the pending confirmation (ignored when there is none)."""
        if self._pending is not None and not self._pending.answer.done():
            self._pending.answer.set_result(True)

    def cancel(self) -> None:
        """Answer no to the pending confirmation (ignored when there is none; "cancel" spoken or typed with
        nothing pending stops the motion in progress instead)."""
        if self._pending is not None and not self._pending.answer.done():
            self._pending.answer.set_result(False)

    def _hard_stop(self, hold: bool = True) -> None:
        """The synchronous part of every stop: the executor, and with ``hold`` the link, halt in this call."""
        if self._executor is not None:
            with contextlib.suppress(Exception):
                self._executor.stop()
        if hold and self._links.link is not None:
            with contextlib.suppress(Exception):
                self._links.link.stop()
        if self._motion is not None and not self._motion.done():
            self._motion.cancel()

    async def _halt_motion(self, hold: bool = True) -> None:
        self._hard_stop(hold)
        motion = self._motion
        if motion is not None and not motion.done():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(motion), 1.0)

    def _queue_empty(self) -> bool:
        return self._queue is None or self._queue.empty()

    def _drop_queued(self, reason: str) -> None:
        if self._queue is None:
            return
        while not self._queue.empty():
            cmd = self._queue.get_nowait()
            self._reject(cmd.text, f"dropped: {reason}", cmd.source)
            if not cmd.done.done():
                cmd.done.set_result(False)

    def _motion_refusal(self) -> str | None:
        """Why motion cannot be accepted now, or None."""
        if self._state.estopped:
            return "emergency-stopped: say or press resume first"
        if self._links.link is None:
            return "the link is down: connect to the arm first"
        if not self._links.up:
            return f"the link is {self._links.state_name}: motion waits for it to come up"
        return None

    # ------------------------------------------------------------------ keyboard actions

    def jog(self, joint: str, delta_deg: float) -> asyncio.Future[bool]:
        """Move one joint by ``delta_deg``. Presses while a jog runs move its target (hold-to-jog).

        The future resolves when the jog (with every press that joined it) arrived, or False if halted.
        """
        done = self._future()
        label = f"jog {joint} {delta_deg:+g} deg"
        try:
            goal = self._jog_goal(joint, delta_deg)
        except Refused as err:
            self._reject(label, str(err), "keyboard")
            done.set_result(False)
            return done
        if self._joining("jog"):
            self._jog_tracker.retarget(goal)
            self._jog_waiters.append(done)
            self._state.targets = tuple(goal)
            self._publish_state()
            return done

        def make() -> JogTracker:
            return JogTracker(
                self._state.joints, goal, self.limits.speed, self.limits.accel, self._frame_s(),
                send=self._send_joints, check=self._joint_problems,
            )

        self._spawn(self._run_tracker(make, "jog", goal, done, label))
        return done

    def _joining(self, kind: str) -> bool:
        """Is a hold-to-jog of this kind ("jog" joints, "jog_tip" fingertip) running, so a press joins it?"""
        return (
            self._jog_tracker is not None and self._motion_source == kind
            and self._motion is not None and not self._motion.done()
        )

    async def _run_tracker(
        self, make: Callable[[], Any], kind: str, goal: Any, done: asyncio.Future[bool], label: str
    ) -> None:
        """Take over from whatever moves, then stream the tracker until it arrives or is halted."""
        await self._preempt()
        refusal = self._motion_refusal()
        if refusal:
            self._reject(label, refusal, "keyboard")
            done.set_result(False)
            return
        tracker = make()
        self._jog_tracker, self._jog_waiters = tracker, [done]
        task = asyncio.create_task(tracker.run(), name=label)
        self._begin_motion(task, kind, goal)
        try:
            ok = await asyncio.shield(task)
        except asyncio.CancelledError:
            if not task.done():
                raise
            ok = False
        finally:
            self._end_motion(task)
        if tracker.problem:
            self._reject(label, f"stopped before {tracker.problem}", "keyboard")
        if ok:
            await self._settle_wire()
        self._publish_state(now=True)
        for waiter in self._jog_waiters if self._jog_tracker is tracker else [done]:
            if not waiter.done():
                waiter.set_result(bool(ok))
        if self._jog_tracker is tracker:
            self._jog_tracker, self._jog_waiters = None, []

    def _send_joints(self, joints: Any) -> None:
        """One setpoint of a streamed jog, through the tapped link (so it is a `frame` like any other)."""
        if self._links.tapped is None or self._links.link is None:
            raise asyncio.CancelledError  # the link went away under the jog
        pulses = servo.joints_to_pulses(self.model, list(joints))
        self._links.link.send_targets(pulses, int(round(self._frame_s() * 1000)))
        self._on_frame(pulses, joints)  # the exact angles, not the 1 us-rounded ones

    def _joint_problems(self, joints: Any) -> list[str]:
        return safety.check_joints(self.model, list(joints))

    def jog_cartesian(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> asyncio.Future[bool]:
        """Move the fingertip in a straight line by (dx, dy, dz) mm, keeping pitch and roll (hold-to-jog:
        presses while it moves extend its target). A target the arm cannot reach is refused up front."""
        done = self._future()
        label = f"jog tip {dx:+g} {dy:+g} {dz:+g} mm"
        refusal = self._motion_refusal()
        if refusal:
            self._reject(label, refusal, "keyboard")
            done.set_result(False)
            return done
        joining = self._joining("jog_tip")
        if joining:
            start = self._jog_tracker.target
        else:
            tip = self._state.tip
            start = (tip.x, tip.y, tip.z)
        goal = [start[0] + dx, start[1] + dy, start[2] + dz]
        try:
            goal_joints = self._tip_goal_joints(goal)
        except Refused as err:
            self._reject(label, str(err), "keyboard")
            done.set_result(False)
            return done
        if joining:
            self._jog_tracker.retarget(goal)
            self._jog_waiters.append(done)
            self._state.targets = tuple(goal_joints)
            self._publish_state()
            return done

        def make() -> TipTracker:
            return TipTracker(
                self.model, self._state.joints, goal, self.limits.speed_scale, self.limits.speed,
                self._frame_s(), send=self._send_joints, check=self._joint_problems,
            )

        self._spawn(self._run_tracker(make, "jog_tip", goal_joints, done, label))
        return done

    def _tip_goal_joints(self, goal: list[float]) -> list[float]:
        """The joints at a fingertip goal (pitch and roll held), or Refused with the IK's reason."""
        tip = self._state.tip
        try:
            q5 = kinematics.inverse(self.model, *goal, tip.pitch, self._state.joints[4], previous_base=self._state.joints[0])
        except kinematics.Rejected as err:
            raise Refused(f"the fingertip cannot go there: {err.message}") from err
        joints = [*map(float, q5), float(self._state.joints[5])]
        self._check_safe(joints)
        return joints

    def gripper(self, action: str) -> asyncio.Future[bool]:
        return self._key_intent(f"{action} the gripper", "gripper", {"action": action})

    def home(self) -> asyncio.Future[bool]:
        return self._key_intent("go home", "action", {"name": "home"})

    def goto_pose(self, name: str) -> asyncio.Future[bool]:
        return self._key_intent(f"go to {name}", "goto_pose", {"pose": name})

    def save_pose(self, name: str) -> bool:
        """Save the current commanded joints under ``name`` in the pose file."""
        if self._poses is None:
            self._reject(f"save pose {name}", "the pose store is not available", "keyboard")
            return False
        try:
            self._poses.save(name, list(self._state.joints))
        except Exception as err:  # noqa: BLE001 - UserError from validation: report, lose nothing
            self._reject(f"save pose {name}", str(err), "keyboard")
            return False
        self.emit("pose", action="saved", name=name, joints=list(self._state.joints))
        return True

    def set_speed(self, percent: int) -> bool:
        if not 5 <= int(percent) <= 100:
            self._reject(f"speed {percent}", "speed must be between 5 and 100 percent", "keyboard")
            return False
        self._state.speed_percent = int(percent)
        self.limits = self._make_limits()
        self.emit("speed", percent=self._state.speed_percent)
        self._publish_state()
        return True

    def _key_intent(self, text: str, name: str, slots: dict[str, Any]) -> asyncio.Future[bool]:
        done = self._future()
        intent = _make_intent(name, slots, text)
        refusal = self._motion_refusal()
        if refusal:
            self._reject(text, refusal, "keyboard")
            done.set_result(False)
            return done
        self._state.last_intent = {"name": name, "slots": slots, "confidence": 1.0, "source": "keyboard", "text": text}
        self.emit("intent", **self._state.last_intent)
        self._spawn(self._preempt_then(_Command(text, "keyboard", intent, done)))
        return done

    def _jog_goal(self, joint: str, delta_deg: float) -> list[float]:
        if joint not in JOINTS:
            raise Refused(f"unknown joint {joint!r}")
        refusal = self._motion_refusal()
        if refusal:
            raise Refused(refusal)
        tracker = self._jog_tracker if self._joining("jog") else None
        goal = [float(v) for v in (tracker.target if tracker is not None else self._state.joints)]
        index = JOINTS.index(joint)
        goal[index] += float(delta_deg)
        spec = self.model.joints[index]
        if not spec.contains(goal[index]):
            raise Refused(f"{joint} would leave its limits ({spec.min_deg:g}..{spec.max_deg:g} deg)")
        self._check_safe(goal)
        return goal

    def _check_safe(self, joints: list[float]) -> None:
        problems = self._joint_problems(joints)
        if problems:
            raise Refused("; ".join(problems))

    def _frame_s(self) -> float:
        return 1.0 / self.config.link.stream_hz

    # ------------------------------------------------------------------ running commands

    async def _command_worker(self) -> None:
        """Voice and script commands, one at a time, each after the previous motion finished."""
        assert self._queue is not None
        while True:
            cmd = await self._queue.get()
            try:
                await self._motion_finished()  # a key motion in progress: the voice command waits for it
                ok = await self._run_command(cmd)
            except asyncio.CancelledError:
                if not cmd.done.done():
                    cmd.done.set_result(False)
                raise
            except Exception as err:  # noqa: BLE001 - a bug in one command must not kill the worker
                log.exception("command %r failed", cmd.text)
                self._fail(f"{cmd.text!r} failed: {err}")
                ok = False
            if not cmd.done.done():
                cmd.done.set_result(ok)

    async def _motion_finished(self) -> None:
        """Wait until no motion runs (each motion, whatever started it, has the arm to itself)."""
        while self._motion is not None and not self._motion.done():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.shield(self._motion)
            await asyncio.sleep(0)

    async def _preempt(self) -> None:
        """A key press takes over: stop the motion in progress (no hold: the key's motion follows at once).

        A voice or script motion overridden this way also loses the commands queued behind it.
        """
        if self._pending is not None and not self._pending.answer.done():
            self._pending.answer.set_result(False)  # a plan waiting for "yes" is overridden too
        if self._motion is not None and not self._motion.done():
            if self._motion_source not in ("keyboard", "jog", "jog_tip"):
                self._drop_queued("overridden by the keyboard")
            await self._halt_motion(hold=False)

    async def _preempt_then(self, cmd: _Command) -> None:
        """A key command (gripper, home, pose, Cartesian jog): take over, then act."""
        await self._preempt()
        try:
            ok = await self._run_command(cmd)
        except Exception as err:  # noqa: BLE001
            log.exception("key command %r failed", cmd.text)
            self._fail(f"{cmd.text!r} failed: {err}")
            ok = False
        if not cmd.done.done():
            cmd.done.set_result(ok)

    async def _run_command(self, cmd: _Command) -> bool:
        refusal = self._motion_refusal()
        if refusal:
            self._reject(cmd.text, refusal, cmd.source)
            return False
        plan = self._plan(cmd)
        if plan is None:
            return False
        if not plan.steps:
            # A plan with nothing to move (e.g. a pose saved by voice) is done once planned.
            self._record_plan(plan)
            return True
        self._record_plan(plan)
        if plan.needs_confirmation:
            if not await self._ask(plan.needs_confirmation):
                self._reject(cmd.text, "not confirmed", cmd.source)  # no, cancel, a key, or no answer in time
                return False
            refusal = self._motion_refusal()
            if refusal:
                self._reject(cmd.text, refusal, cmd.source)
                return False
        return await self._execute(plan, cmd)

    def _plan(self, cmd: _Command) -> Plan | None:
        if cmd.intent.name == "save_pose":
            return self._save_pose_plan(cmd)
        if cmd.intent.name == "record":
            return self._record(cmd.intent, cmd.text, cmd.source)
        context = PlanContext(
            model=self.model,
            limits=self.limits,
            current_joints=list(self._state.joints),
            poses=self._poses,
            holding=self._state.holding,
            pick_spot=_spot(self.config.actions.pick_xyz),
            place_spot=_spot(self.config.actions.place_xyz),
        )
        result = plan_intent(cmd.intent, context)
        if isinstance(result, intents.Rejection):
            self._reject(cmd.text, result.reason, cmd.source)
            return None
        return result

    def _save_pose_plan(self, cmd: _Command) -> Any:
        """'save pose NAME' moves nothing: save now and hand back an empty plan."""
        name = str(cmd.intent.slots.get("pose", "")).strip()
        if not name or not self.save_pose(name):
            if not name:
                self._reject(cmd.text, "a pose needs a name", cmd.source)
            return None
        return Plan(steps=[], description=f"saved the current pose as {name!r}")

    # ------------------------------------------------------------------ sequences: recording, playback

    def start_recording(self, name: str, live: bool = False) -> bool:
        """Start recording the sequence ``name``: step by step (``record_step``), or ``live`` from every move."""
        action = "live" if live else "start"
        return self._record(_make_intent("record", {"action": action, "sequence": name}, f"record sequence {name}"),
                            f"record sequence {name}", "keyboard") is not None

    def record_step(self) -> bool:
        """Add the current pose to the recording as its next step."""
        return self._record(_make_intent("record", {"action": "step"}, "add step"), "add step", "keyboard") is not None

    def stop_recording(self) -> bool:
        """Save the recording as a sequence in the pose file (it stays open if it cannot be saved)."""
        text = "save the sequence"
        return self._record(_make_intent("record", {"action": "stop"}, text), text, "keyboard") is not None

    def cancel_recording(self) -> bool:
        text = "cancel the recording"
        return self._record(_make_intent("record", {"action": "cancel"}, text), text, "keyboard") is not None

    def play_sequence(self, name: str, loops: int = 1) -> asyncio.Future[bool]:
        """Play a saved sequence ``loops`` times (0: until stopped) at the current speed; a key action."""
        return self._key_intent(f"play sequence {name}", "play_sequence", {"sequence": name, "loops": int(loops)})

    def _record(self, intent: Any, text: str, source: str) -> Plan | None:
        """A ``record`` intent: act on the recording now and hand back an empty plan (nothing moves),
        or refuse with the reason (None)."""
        assert self._recording is not None
        action = str(intent.slots.get("action"))
        joints = list(self._state.joints)
        try:
            if action in ("start", "live"):
                recording = self._recording.start(str(intent.slots.get("sequence", "")), action == "live", joints)
                description = f"recording sequence {recording.name}" + (" live" if recording.live else "")
            elif action == "step":
                recording = self._recording.add_step(joints)
                description = f"step {recording.step_count} of {recording.name}"
            elif action == "stop":
                name, count = self._recording.save()
                description = f"saved sequence {name} with {count} steps"
            elif action == "cancel":
                recording = self._recording.cancel()
                description = f"recording {recording.name} thrown away"
            else:
                raise RecordingError(f"record can start, live, step, stop or cancel, not {action!r}")
        except UserError as err:  # RecordingError, or the store refusing a name or a step
            self._reject(text, str(err), source)
            return None
        self._state.recording = self._recording.view()
        self.emit("recording", action=action, description=description, recording=self._state.recording)
        self._publish_state()
        return Plan(steps=[], description=description)

    def _record_plan(self, plan: Any) -> None:
        steps = [step.label for step in plan.all_steps()]
        self._state.last_plan = {"description": plan.description, "steps": steps}
        self.emit("plan", description=plan.description, steps=steps)
        self._say(plan.description)

    async def _ask(self, reason: str) -> bool:
        timeout_s = self.confirm_timeout_s
        answer: asyncio.Future[bool] = self._future()
        self._pending = _Pending(reason, answer, timeout_s)
        self._state.pending_confirmation = {"reason": reason, "timeout_s": timeout_s}
        self.emit("confirm", reason=reason, timeout_s=timeout_s)
        timed_out = False
        try:
            ok = await asyncio.wait_for(answer, timeout_s)
        except asyncio.TimeoutError:
            ok, timed_out = False, True
        finally:
            self._pending = None
            self._state.pending_confirmation = None
        self.emit("confirmed", answer="timeout" if timed_out else ("yes" if ok else "no"))
        return ok

    async def _execute(self, plan: Any, cmd: _Command) -> bool:
        """Run the plan on the executor; the task is what stops/e-stops/keys cancel."""
        await self._motion_finished()  # defensive: one motion at a time, whatever the timing
        task = asyncio.create_task(self._run_executor(plan), name=f"motion {cmd.text}")
        final = _final_joints(plan)
        self._begin_motion(task, cmd.source, final)
        refused: str | None = None
        try:
            completed = await asyncio.shield(task)
        except asyncio.CancelledError:
            if not task.done():
                raise
            completed = False
        except UserError as err:  # execution.UnsafePlan: the executor's last gate refused it, nothing moved
            completed, refused = False, str(err)
        finally:
            self._end_motion(task)
        if refused is not None:
            self._reject(cmd.text, refused, cmd.source)
            return False
        if completed:
            await self._settle_wire()  # interrupted: the post-stop resync reads where the board holds
        if completed and final is not None and self._motion is task:
            self._state.joints = tuple(final)
            self._update_tip(pulses_known=True)
        self._apply_plan_effects(plan, completed)
        self._publish_state(now=True)
        if not completed and plan.loop_steps and not self._state.estopped and refused is None:
            return True  # "loop until stopped" ends with a stop: that is its normal end, not a failure
        if not completed:
            self._reject(cmd.text, "interrupted before the motion finished", cmd.source)
        return completed

    def _begin_motion(self, task: asyncio.Task[Any], source: str, goal: Any) -> None:
        self._motion, self._motion_source = task, source
        if goal is not None:
            self._state.targets = tuple(float(v) for v in goal)
        self._state.moving = True
        self._publish_state()

    def _end_motion(self, task: asyncio.Task[Any]) -> None:
        """Clear the moving flags, unless a newer motion already took over."""
        if self._motion is task:
            self._motion_source = None
            self._state.moving = False
            self._state.progress = None
            if self._recording is not None and self._recording.sample(self._state.joints):
                self._state.recording = self._recording.view()  # a live recording takes the motion's end

    async def _settle_wire(self) -> None:
        """After a motion: show exactly the pulses the wire carried last (see LinkSupervisor.settled_wire)."""
        wire = await self._links.settled_wire()
        if wire:
            self._state.pulses_us = servo.pulses_by_joint(self.model, list(wire))

    async def _run_executor(self, plan: Any) -> bool:
        assert self._executor is not None
        try:
            result = await self._executor.run(plan, self._on_progress)
        except asyncio.CancelledError:
            with contextlib.suppress(Exception):
                self._executor.stop()
            return False
        return result and not (self._state.estopped or self._executor.stopped)

    def _apply_plan_effects(self, plan: Plan, completed: bool) -> None:
        if completed and plan.holding_after is not None:
            self._state.holding = plan.holding_after

    def _on_progress(self, progress: Progress) -> None:
        """Executor progress: the label, the fraction of the pass, which step of how many, which loop pass."""
        view = {"label": progress.label, "fraction": round(progress.fraction, 4), "step": progress.step_index + 1,
                "steps": progress.step_count, "loop": progress.loop}
        self._state.progress = view
        self.emit("progress", **view)

    def _on_frame(self, pulses_by_channel: list[int], joints: Any = None) -> None:
        """Every setpoint handed to the link, as sent: the `frame` event and the commanded joints
        (``joints`` when the sender knows them exactly, else read back from the pulses)."""
        now = time.monotonic()
        by_joint = {name: int(v) for name, v in servo.pulses_by_joint(self.model, list(pulses_by_channel)).items()}
        self._state.pulses_us = by_joint
        if joints is None:
            joints = servo.pulses_to_joints(self.model, list(pulses_by_channel))
        self._state.joints = tuple(float(v) for v in joints)
        self._update_tip(pulses_known=True)
        self._bus.publish(Event("frame", now, {"pulses_us": by_joint}))
        self._publish_state()

    # ------------------------------------------------------------------ voice

    async def set_listening(self, mode: str) -> bool:
        """"on" (the microphone feeds the recognizer), "off" (microphone closed), or "push_to_talk" (the
        microphone is open but feeds the recognizer only while ``push_to_talk(True)``).

        A microphone that cannot be opened leaves listening "off" with the reason in ``voice_reason`` (and
        an `error` event); the keyboard, typed commands and WAV files still work. Returns False then.
        """
        if mode not in LISTEN_MODES:
            self._fail(f"listening mode must be one of {', '.join(LISTEN_MODES)}, not {mode!r}")
            return False
        ok = True
        if mode == "off":
            if self._voice is not None:
                self._voice.close_microphone()
        else:
            voice = await self._ensure_voice()
            ok = voice is not None
            if voice is not None:
                try:
                    await voice.open_microphone()
                except Exception as err:  # noqa: BLE001 - AudioUnavailable: no device, no PortAudio
                    self._state.voice_reason = f"microphone: {err}"
                    self._fail(self._state.voice_reason)
                    ok = False
        self._state.listening = mode if ok else "off"
        self.emit(
            "listening", mode=self._state.listening, available=self._state.voice_available,
            reason=self._state.voice_reason,
        )
        return ok

    async def play_wav(self, path: str | Path, realtime: bool = True, wait: bool = True) -> bool:
        """Feed a WAV file through the real recognizer into the same pipeline as the microphone (demo, tests).

        Returns once the file has been decoded and (with ``wait``) its commands have run or been refused.
        """
        voice = await self._ensure_voice()
        if voice is None:
            return False
        ok = await voice.play_file(Path(path), realtime)
        if wait:
            await self.wait_idle()
        return ok

    async def wait_idle(self) -> None:
        """Wait until no command is queued and no motion is running."""
        assert self._queue is not None
        while not self._queue.empty() or (self._motion is not None and not self._motion.done()) or self._pending:
            await asyncio.sleep(0.02)
        await asyncio.sleep(0)

    async def _ensure_voice(self) -> Any:
        if self._voice is not None:
            return self._voice
        from console.engine.voice import VoicePipeline

        voice = VoicePipeline(self)
        try:
            await voice.open()
        except Exception as err:  # noqa: BLE001 - no model, no backend: the console goes on without voice
            self._state.voice_available = False
            self._state.voice_reason = str(err)
            self._fail(f"voice is unavailable: {err}")
            return None
        self._state.voice_available = True
        self._state.voice_reason = ""
        self._voice = voice
        return voice

    # called by the voice pipeline on the loop -------------------------------------------------------

    def on_speech_stop(self, word: str, text: str, heard_t: float | None = None) -> None:
        """A stop word heard in a recognizer result (partial or final): act before anything else.

        ``heard_t`` is when the recognizer thread saw it; the event reports the hand-over latency.
        """
        detail: dict[str, Any] = {"text": text}
        if heard_t is not None:
            detail["latency_ms"] = round((time.monotonic() - heard_t) * 1000.0, 3)
        if word == "emergency_stop":
            self.emergency_stop("voice", **detail)
        else:
            self.halt("voice", **detail)

    def on_partial(self, text: str) -> None:
        self._state.partial_text = text
        self.emit("transcript", kind="partial", text=text, confidence=0.0)

    def on_final(self, text: str, confidence: float, acted_stop: str | None, rejected: str | None = None) -> None:
        """A final result. A recognizer-rejected final is shown and refused, never parsed into motion.

        A final with no words and no rejection (the endpointer closed on a noise) is not an utterance:
        nothing to show or refuse, only the partial text is cleared. A wordless final the recognizer
        rejected was speech it could not place: that is shown and refused, so the operator knows.
        """
        self._state.partial_text = ""
        if not text.strip() and rejected is None:
            return
        self._state.last_final = {"text": text, "confidence": confidence}
        self.emit("transcript", kind="final", text=text, confidence=round(confidence, 4), rejected=rejected)
        if rejected is not None:
            self._reject(text, f"not recognized as a command ({rejected})", "voice")
            return
        floor = self.config.voice.min_confidence
        if text.strip() and confidence < floor:
            self._reject(text, f"heard with confidence {confidence:.2f}, below [voice] min_confidence {floor:.2f}", "voice")
            return
        # Even when its stop word already acted on a partial, the final is parsed: "stop listening" must
        # still turn listening off, and stopping twice is harmless.
        if text.strip():
            self.submit_text(text, "voice", confidence)

    def push_to_talk(self, active: bool) -> None:
        """In push_to_talk mode the microphone feeds the recognizer only while this is active (a toggle key)."""
        if self._voice is not None:
            self._voice.set_talking(active)
        self.emit("talk", active=bool(active))

    def on_level(self, dbfs: float) -> None:
        self._state.mic_level_dbfs = dbfs
        self.emit("level", dbfs=round(dbfs, 1))

    def on_voice_died(self, voice: Any) -> None:
        """The recognizer process ended (crashed, killed): report it; the next use starts a fresh one."""
        if self._voice is voice:
            self._voice = None
            self._state.voice_available = False
            self._spawn(voice.close())  # its microphone and threads
            if not self._stopping:
                self.on_voice_error("the speech recognizer stopped; it restarts on the next use")

    def on_voice_error(self, message: str) -> None:
        """The recognizer failed, or the microphone went away: voice is off, everything else goes on."""
        self._state.voice_reason = message
        self._fail(message)
        if self._state.listening != "off":
            self._state.listening = "off"
            if self._voice is not None:
                self._voice.close_microphone()
            self.emit("listening", mode="off", available=self._state.voice_available, reason=message)

    # ------------------------------------------------------------------ helpers

    def _future(self) -> asyncio.Future[bool]:
        loop = self._loop or asyncio.get_event_loop()
        return loop.create_future()

    def _spawn(self, coro: Any) -> asyncio.Task[Any]:
        """A background task the engine owns: cancelled at stop(), and a crash in it is an `error` event."""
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
            self._fail(f"internal error in {task.get_name()}: {err}")

    def _reject(self, text: str, reason: str, source: str) -> None:
        self._state.last_rejection = {"text": text, "reason": reason, "source": source}
        self.emit("rejected", text=text, reason=reason, source=source)
        self._say(reason)

    def _fail(self, message: str) -> None:
        self._state.errors.append({"t": time.monotonic(), "message": message})
        self.emit("error", message=message)

    def _say(self, text: str) -> None:
        if self._speaker is not None:
            with contextlib.suppress(Exception):
                self._speaker.say(text)

    def _update_tip(self, pulses_known: bool = False) -> None:
        if not pulses_known and not self._state.pulses_us:
            # Before the first frame: what the home pose would put on the wire (shown, not yet sent).
            by_channel = servo.joints_to_pulses(self.model, list(self._state.joints))
            self._state.pulses_us = dict(servo.pulses_by_joint(self.model, by_channel))
        joints = list(self._state.joints)
        tip = kinematics.forward(self.model, joints)
        self._state.points = tuple(kinematics.points(self.model, joints).as_list())
        self._state.tip = TipState(float(tip.x), float(tip.y), float(tip.z), float(tip.pitch), float(tip.roll))

    def _publish_state(self, now: bool = False) -> None:
        """Emit a `state` event, coalesced to STATE_EVENT_PERIOD_S unless ``now``."""
        if now or self._loop is None:
            if self._state_flush is not None:
                self._state_flush.cancel()
                self._state_flush = None
            self._emit_state()
            return
        if self._state_flush is None:
            self._state_flush = self._loop.call_later(STATE_EVENT_PERIOD_S, self._emit_state)

    def _emit_state(self) -> None:
        self._state_flush = None
        s = self._state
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


# ---------------------------------------------------------------------- small helpers


def _final_joints(plan: Plan) -> list[float] | None:
    """Where the plan ends (None for a plan that loops until stopped: it has no end)."""
    if plan.loop_steps:
        return None
    for step in reversed(plan.steps):
        if len(step.trajectory.joints):
            return [float(v) for v in step.trajectory.joints[-1]]
    return None


def _spot(xyz: list[float]) -> tuple[float, float, float]:
    x, y, z = xyz  # the config checks there are three
    return float(x), float(y), float(z)


def _make_intent(name: str, slots: dict[str, Any], text: str) -> intents.Intent:
    return intents.Intent(name=name, slots=dict(slots), confidence=1.0, text=text)
