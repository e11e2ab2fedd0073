"""From a command to the arm: the queue, who may take over, confirmations, planning and recording.

Why its own piece: this is where the engine's rules about *order* live (docs/engine.md):

* Control intents (stop, resume, speed, yes/cancel, ...) act at once (``console.engine.commands``).
* Voice and script commands wait in a bounded queue and run one at a time, each after the previous motion.
* A key press (jog, gripper, home, go to pose) overrides a voice or script motion in progress: that motion
  is stopped, the queued voice commands are dropped (each with a ``rejected`` event), then the key acts.
* A plan that needs confirmation waits for yes/cancel, at most ``confirm_timeout_s``.
* Every refusal is a ``rejected`` event with a reason; nothing moves on input the parser did not turn into
  an Intent.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Any

from console.arm import kinematics, safety
from console.arm.plan import Plan
from console.arm.jog import JogTracker, TipTracker
from console.arm.planner import PlanContext
from console.arm.planner import plan as plan_intent
from console.arm.planner import undo_plan
from console.engine.commands import IMMEDIATE_INTENTS, act_now
from console.engine.recording import RecordingError, SequenceRecording
from console.errors import UserError
from console.state import JOINTS
from console.voice import intents
from console.voice.interpreter import Heard

if TYPE_CHECKING:  # pragma: no cover
    from console.engine.core import Engine

log = logging.getLogger(__name__)

__all__ = ["COMMAND_QUEUE_LIMIT", "CONFIRM_TIMEOUT_S", "Command", "Dispatcher", "Pending", "Refused"]

CONFIRM_TIMEOUT_S = 10.0  # a plan that needs confirmation is cancelled after this long without an answer
COMMAND_QUEUE_LIMIT = 8  # queued voice/script commands; more than this and the operator is told "busy"
KEY_SOURCES = ("keyboard", "jog", "jog_tip")  # motions a key started: a key press never drops voice commands for them


class Refused(Exception):
    """An action that does not apply right now; ``str()`` is the reason shown to the operator."""


@dataclass
class Command:
    """One voice/script/keyboard command on its way to the arm."""

    text: str
    source: str
    intent: Any
    done: asyncio.Future[bool]
    check: str | None = None  # a read-back question before it moves the arm (Heard.check)


@dataclass
class Pending:
    """A plan waiting for the operator's yes/cancel."""

    reason: str
    answer: asyncio.Future[bool]
    timeout_s: float
    #: Why it was not confirmed, when the answer came with a reason (a headless run that cannot wait).
    why_not: str = "not confirmed"
    #: Who answered: the operator, the script (a yes/cancel line), ``--yes``, or the headless policy.
    by: str = "operator"


class ConfirmPolicy(str, Enum):
    """Who answers a confirmation: the operator (``ASK``), nobody (``REFUSE``: fail at once) or ``YES``.

    A console at a desk asks and waits. A headless script has nobody to ask: without ``--yes`` a question
    fails its line at once with the reason (a script can answer it with a ``yes`` line after it, which the
    runner answers before this policy applies); ``--yes`` answers yes and logs that it did.
    """

    ASK = "ask"
    REFUSE = "refuse"
    YES = "yes"


class Dispatcher:
    """Turns commands into motions for one Engine, in the order the rules above say."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.publisher = engine.publisher
        self.motion = engine.motion
        self.state = engine.state
        self.queue: asyncio.Queue[Command] | None = None
        self.pending: Pending | None = None
        self.recording: SequenceRecording | None = None
        self.confirm_timeout_s = CONFIRM_TIMEOUT_S
        self.confirm_policy = ConfirmPolicy.ASK

    def start(self) -> asyncio.Task[None]:
        """Create the queue and the worker task that runs queued commands (the engine owns the task)."""
        self.queue = asyncio.Queue(maxsize=COMMAND_QUEUE_LIMIT)
        return asyncio.create_task(self._worker(), name="engine-commands")

    @property
    def idle(self) -> bool:
        """No command queued, none waiting for an answer."""
        return (self.queue is None or self.queue.empty()) and self.pending is None

    # ------------------------------------------------------------------ text

    def submit_text(self, text: str, source: str, confidence: float | None) -> asyncio.Future[bool]:
        """See ``Engine.submit_text``: a typed or scripted line, through the one interpreter."""
        heard = self.engine.interpreter.typed(text, 1.0 if confidence is None else float(confidence))
        return self.dispatch(heard, source)

    def dispatch(self, heard: Heard, source: str) -> asyncio.Future[bool]:
        """Act on the interpreter's verdict (a typed line or a final): its stop first, then its intent.

        Returns a future: True once the command was carried out, False when it was refused.
        """
        done = self._future()
        if not heard.is_utterance:
            done.set_result(False)
            return done
        if heard.stop == "emergency_stop":
            self.engine.emergency_stop(source)
        elif heard.stop == "stop" and (self.state.moving or not self.idle):
            self.engine.halt(source)  # a stop word anywhere halts, whatever the rest means ("stop listening")
        if source == "voice" and self.state.voice_paused:  # nothing heard is executed (stops above still act)
            return self._refuse(done, heard.text, f"voice is paused: {self.state.voice_paused}", source)
        if heard.intent is None:
            if heard.rejection is None:  # a line that only e-stopped: done
                done.set_result(heard.stop is not None)
                return done
            return self._refuse(done, heard.text, heard.rejection.reason, source)
        intent, text = heard.intent, heard.text
        self._announce(intent, source, text)
        if heard.repeat:  # the stop its stop word already acted on: shown, not done twice
            done.set_result(True)
            return done
        if intent.name in IMMEDIATE_INTENTS:
            done.set_result(act_now(self.engine, intent, source, text))
            return done
        refusal = self.motion.refusal()
        if refusal:
            return self._refuse(done, text, refusal, source)
        if source == "keyboard" and intent.name == "record":
            done.set_result(self._record_intent(intent, text, source) is not None)  # moves nothing: no preempt
            return done
        command = Command(text, source, intent, done, heard.check)
        if source == "keyboard":
            self.engine.spawn(self._preempt_then(command))
            return done
        assert self.queue is not None
        try:
            self.queue.put_nowait(command)
        except asyncio.QueueFull:
            self._refuse(done, text, "busy: too many commands are waiting; say stop or wait", source)
        return done

    def _announce(self, intent: Any, source: str, text: str) -> None:
        self.state.last_intent = {"name": intent.name, "slots": dict(intent.slots),
                                  "confidence": float(intent.confidence), "source": source, "text": text}
        self.publisher.emit("intent", **self.state.last_intent)
        self.publisher.note_outcome(text, source, f"understood it as {intent.name}")

    def _refuse(self, done: asyncio.Future[bool], text: str, reason: str, source: str) -> asyncio.Future[bool]:
        self.publisher.reject(text, reason, source)
        if not done.done():
            done.set_result(False)
        return done

    # ------------------------------------------------------------------ keys

    def key_intent(self, text: str, name: str, slots: dict[str, Any]) -> asyncio.Future[bool]:
        """A key that means a command (gripper, home, go to pose, play): it takes over from voice."""
        done = self._future()
        refusal = self.motion.refusal()
        if refusal:
            return self._refuse(done, text, refusal, "keyboard")
        intent = intents.Intent(name=name, slots=dict(slots), confidence=1.0, text=text)
        self._announce(intent, "keyboard", text)
        self.engine.spawn(self._preempt_then(Command(text, "keyboard", intent, done)))
        return done

    def jog(self, joint: str, delta_deg: float) -> asyncio.Future[bool]:
        """See ``Engine.jog``."""
        done = self._future()
        label = f"jog {joint} {delta_deg:+g} deg"
        try:
            goal = self._jog_goal(joint, delta_deg)
        except Refused as err:
            return self._refuse(done, label, str(err), "keyboard")
        if self.motion.joining("jog"):
            self.motion.retarget(goal, goal, done)
            return done
        engine = self.engine

        def make() -> JogTracker:
            limits = engine.limits
            return JogTracker(engine.model, self.state.joints, goal, limits.speed, limits.accel, self.motion.frame_s)

        engine.spawn(self._follow(make, "jog", goal, done, label))
        return done

    def jog_cartesian(self, dx: float, dy: float, dz: float) -> asyncio.Future[bool]:
        """See ``Engine.jog_cartesian``."""
        done = self._future()
        label = f"jog tip {dx:+g} {dy:+g} {dz:+g} mm"
        refusal = self.motion.refusal()
        if refusal:
            return self._refuse(done, label, refusal, "keyboard")
        joining = self.motion.joining("jog_tip")
        if joining:
            assert self.motion.tracker is not None
            start = tuple(self.motion.tracker.target)
        else:
            tip = self.state.tip
            start = (tip.x, tip.y, tip.z)
        goal = [start[0] + dx, start[1] + dy, start[2] + dz]
        try:
            goal_joints = self._tip_goal_joints(goal)
        except Refused as err:
            return self._refuse(done, label, str(err), "keyboard")
        if joining:
            self.motion.retarget(goal, goal_joints, done)
            return done
        engine = self.engine

        def make() -> TipTracker:
            limits = engine.limits
            return TipTracker(engine.model, self.state.joints, goal, limits.speed_scale, limits.speed,
                              self.motion.frame_s)

        engine.spawn(self._follow(make, "jog_tip", goal_joints, done, label))
        return done

    async def _follow(self, make: Any, kind: str, goal: Any, done: asyncio.Future[bool], label: str) -> None:
        """Take over from whatever moves, then stream the tracker until it arrives or is halted."""
        await self.preempt()
        refusal = self.motion.refusal()
        if refusal:
            self._refuse(done, label, refusal, "keyboard")
            return
        await self.motion.follow(make(), kind, goal, label, done)

    def _jog_goal(self, joint: str, delta_deg: float) -> list[float]:
        if joint not in JOINTS:
            raise Refused(f"unknown joint {joint!r}")
        refusal = self.motion.refusal()
        if refusal:
            raise Refused(refusal)
        tracker = self.motion.tracker if self.motion.joining("jog") else None
        goal = [float(v) for v in (tracker.target if tracker is not None else self.state.joints)]
        index = JOINTS.index(joint)
        goal[index] += float(delta_deg)
        spec = self.engine.model.joints[index]
        if not spec.contains(goal[index]):
            raise Refused(f"{joint} would leave its limits ({spec.min_deg:g}..{spec.max_deg:g} deg)")
        self._check_safe(goal)
        return goal

    def _tip_goal_joints(self, goal: list[float]) -> list[float]:
        """The joints at a fingertip goal (pitch and roll held), or Refused with the IK's reason."""
        tip, joints = self.state.tip, self.state.joints
        try:
            q5 = kinematics.inverse(self.engine.model, *goal, tip.pitch, joints[4], previous_base=joints[0])
        except kinematics.Rejected as err:
            raise Refused(f"the fingertip cannot go there: {err.message}") from err
        result = [*map(float, q5), float(joints[5])]
        self._check_safe(result)
        return result

    def _check_safe(self, joints: list[float]) -> None:
        problems = safety.check_joints(self.engine.model, joints)
        if problems:
            raise Refused("; ".join(problems))

    # ------------------------------------------------------------------ running commands

    async def _worker(self) -> None:
        """Voice and script commands, one at a time, each after the previous motion finished."""
        assert self.queue is not None
        while True:
            cmd = await self.queue.get()
            try:
                await self.motion.finished()  # a key motion in progress: the voice command waits for it
                ok = await self._run(cmd)
            except asyncio.CancelledError:
                if not cmd.done.done():
                    cmd.done.set_result(False)
                raise
            except Exception as err:  # noqa: BLE001 - a bug in one command must not kill the worker
                log.exception("command %r failed", cmd.text)
                self.publisher.fail(f"{cmd.text!r} failed: {err}")
                ok = False
            if not cmd.done.done():
                cmd.done.set_result(ok)

    async def preempt(self) -> None:
        """A key press takes over: stop the motion in progress (no hold: the key's motion follows at once).

        A voice or script motion overridden this way also loses the commands queued behind it.
        """
        self.answer(False)  # a plan waiting for "yes" is overridden too
        if self.motion.moving:
            if self.motion.source not in KEY_SOURCES:
                self.drop_queued("overridden by the keyboard")
            await self.motion.halt(hold=False)

    async def _preempt_then(self, cmd: Command) -> None:
        """A key command (gripper, home, pose, play): take over, then act."""
        await self.preempt()
        try:
            ok = await self._run(cmd)
        except Exception as err:  # noqa: BLE001
            log.exception("key command %r failed", cmd.text)
            self.publisher.fail(f"{cmd.text!r} failed: {err}")
            ok = False
        if not cmd.done.done():
            cmd.done.set_result(ok)

    async def _run(self, cmd: Command) -> bool:
        refusal = self.motion.refusal()
        if refusal:
            self.publisher.reject(cmd.text, refusal, cmd.source)
            return False
        plan = self._plan(cmd)
        if plan is None:
            return False
        self._announce_plan(plan)
        if not plan.steps:
            if cmd.intent.name == "undo":
                self.motion.history.forget_last()  # already where it was
            return True  # a plan with nothing to move (a pose saved by voice, a recording step) is done once planned
        for question in (cmd.check, plan.needs_confirmation):  # was it heard right, then is it wise
            if question and not await self._confirmed(question, cmd):
                return False
        return await self._execute(plan, cmd)

    async def _confirmed(self, question: str, cmd: Command) -> bool:
        """Ask; False (with the refusal said) on no, cancel, a key, no answer in time, or motion refused since."""
        confirmed, why_not = await self._ask(question)
        refusal = why_not if not confirmed else self.motion.refusal()
        if refusal:
            self.publisher.reject(cmd.text, refusal, cmd.source)
            return False
        return True

    async def _execute(self, plan: Plan, cmd: Command) -> bool:
        try:
            undoing = cmd.intent.name == "undo"
            completed = await self.motion.run_plan(plan, cmd.text, cmd.source, remember=not undoing)
            if completed and undoing:
                self.motion.history.forget_last()  # back where it was: the next undo goes one further
        except UserError as err:  # execution.UnsafePlan: the executor's last gate refused it, nothing moved
            self.publisher.reject(cmd.text, str(err), cmd.source)
            return False
        failure = self.motion.failure
        if not completed and plan.loop_steps and not self.state.estopped and failure is None:
            return True  # "loop until stopped" ends with a stop: that is its normal end, not a failure
        if not completed:
            self.publisher.reject(cmd.text, failure or "interrupted before the motion finished", cmd.source)
        return completed

    def _plan(self, cmd: Command) -> Plan | None:
        if cmd.intent.name == "save_pose":
            return self._save_pose_plan(cmd)
        if cmd.intent.name == "record":
            return self._record_intent(cmd.intent, cmd.text, cmd.source)
        engine = self.engine
        context = self._context()
        if cmd.intent.name == "undo":
            before = self.motion.history.last()
            if before is None:
                self.publisher.reject(cmd.text, "there is nothing to undo: no motion since the console started",
                                      cmd.source)
                return None
            result = undo_plan(context, before)
        else:
            result = plan_intent(cmd.intent, context)
        if isinstance(result, intents.Rejection):
            self.publisher.reject(cmd.text, result.reason, cmd.source)
            return None
        return result

    def _context(self) -> PlanContext:
        """What the planner needs to know about the world right now."""
        engine = self.engine
        return PlanContext(
            model=engine.model,
            limits=engine.limits,
            current_joints=list(self.state.joints),
            poses=engine.poses,
            holding=self.state.holding,
            pick_spot=_spot(engine.config.actions.pick_xyz),
            place_spot=_spot(engine.config.actions.place_xyz),
        )

    def _announce_plan(self, plan: Plan) -> None:
        steps = [step.label for step in plan.all_steps()]
        self.state.last_plan = {"description": plan.description, "steps": steps}
        self.publisher.emit("plan", description=plan.description, steps=steps)
        self.publisher.say(plan.description)

    # ------------------------------------------------------------------ poses

    def save_pose(self, name: str, source: str = "keyboard", text: str | None = None) -> bool:
        """Save the current commanded joints under ``name`` in the pose file; a refusal names the command as
        given (``text``: the spoken or script line) and its source."""
        poses = self.engine.poses
        said = text or f"save pose {name}"
        if poses is None:
            self.publisher.reject(said, "the pose store is not available", source)
            return False
        try:
            poses.save(name, list(self.state.joints))
        except Exception as err:  # noqa: BLE001 - UserError from validation: report, lose nothing
            self.publisher.reject(said, str(err), source)
            return False
        self.publisher.emit("pose", action="saved", name=name, joints=list(self.state.joints))
        return True

    def _save_pose_plan(self, cmd: Command) -> Plan | None:
        """'save pose NAME' moves nothing: save now and hand back an empty plan."""
        name = str(cmd.intent.slots.get("pose", "")).strip()
        if not name:
            self.publisher.reject(cmd.text, "a pose needs a name", cmd.source)
            return None
        if not self.save_pose(name, cmd.source, cmd.text):
            return None
        return Plan(steps=[], description=f"saved the current pose as {name!r}")

    # ------------------------------------------------------------------ sequences

    def record(self, action: str, sequence: str, text: str, source: str) -> Plan | None:
        """Act on the recording (start, live, step, stop, cancel) and hand back an empty plan (nothing
        moves), or refuse with the reason (None)."""
        assert self.recording is not None
        recording_ = self.recording
        joints = list(self.state.joints)
        try:
            if action in ("start", "live"):
                recording = recording_.start(sequence, action == "live", joints)
                description = f"recording sequence {recording.name}" + (" live" if recording.live else "")
            elif action == "step":
                recording = recording_.add_step(joints)
                description = f"step {recording.step_count} of {recording.name}"
            elif action == "stop":
                name, count = recording_.save()
                description = f"saved sequence {name} with {count} steps"
            elif action == "cancel":
                recording = recording_.cancel()
                description = f"recording {recording.name} thrown away"
            else:
                raise RecordingError(f"record can start, live, step, stop or cancel, not {action!r}")
        except UserError as err:  # RecordingError, or the store refusing a name or a step
            self.publisher.reject(text, str(err), source)
            return None
        self.state.recording = recording_.view()
        self.publisher.emit("recording", action=action, description=description, recording=self.state.recording)
        self.publisher.publish()
        return Plan(steps=[], description=description)

    def _record_intent(self, intent: Any, text: str, source: str) -> Plan | None:
        return self.record(str(intent.slots.get("action")), str(intent.slots.get("sequence", "")), text, source)

    def sample_recording(self) -> None:
        """A motion ended: a live recording takes its end as a step."""
        if self.recording is not None and self.recording.sample(self.state.joints):
            self.state.recording = self.recording.view()

    # ------------------------------------------------------------------ confirmations and the queue

    async def _ask(self, reason: str) -> tuple[bool, str]:
        """Ask (an event the views show), then the answer and, when it is no, why (see ConfirmPolicy)."""
        timeout_s = self.confirm_timeout_s
        answer: asyncio.Future[bool] = self._future()
        pending = self.pending = Pending(reason, answer, timeout_s)
        self.state.pending_confirmation = {"reason": reason, "timeout_s": timeout_s}
        self.publisher.emit("confirm", reason=reason, timeout_s=timeout_s)  # a listener may answer right here
        if not answer.done():
            self._apply_policy(pending)
        timed_out = False
        try:
            ok = await asyncio.wait_for(answer, timeout_s)
        except asyncio.TimeoutError:
            ok, timed_out = False, True
        finally:
            self.pending = None
            self.state.pending_confirmation = None
        self.publisher.emit("confirmed", answer="timeout" if timed_out else ("yes" if ok else "no"),
                            by=pending.by, reason=reason)
        return ok, pending.why_not

    def _apply_policy(self, pending: Pending) -> None:
        if self.confirm_policy == ConfirmPolicy.YES:
            pending.by = "--yes"  # the confirmed event says so: the log shows every question answered for you
            pending.answer.set_result(True)
        elif self.confirm_policy == ConfirmPolicy.REFUSE:
            pending.by = "headless"
            pending.why_not = (f"it needs a yes ({pending.reason}) and nobody is asked in a headless run: "
                               "put a line 'yes' (or 'cancel') after it, or run with --yes")
            pending.answer.set_result(False)

    def answer(self, yes: bool, by: str = "operator") -> bool:
        """Answer the pending confirmation; False when nothing is waiting for an answer."""
        if self.pending is None or self.pending.answer.done():
            return False
        self.pending.by = by
        self.pending.answer.set_result(yes)
        return True

    def drop_queued(self, reason: str) -> None:
        if self.queue is None:
            return
        while not self.queue.empty():
            cmd = self.queue.get_nowait()
            self.publisher.reject(cmd.text, f"dropped: {reason}", cmd.source)
            if not cmd.done.done():
                cmd.done.set_result(False)

    async def wait_idle(self) -> None:
        """Wait until no command is queued, none waits for an answer, and no motion is running."""
        while not self.idle or self.motion.moving:
            await asyncio.sleep(0.02)
        await asyncio.sleep(0)

    def _future(self) -> asyncio.Future[bool]:
        return (self.engine.loop or asyncio.get_event_loop()).create_future()


def _spot(xyz: list[float]) -> tuple[float, float, float]:
    x, y, z = xyz  # the config checks there are three
    return float(x), float(y), float(z)

