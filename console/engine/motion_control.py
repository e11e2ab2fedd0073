"""The one motion at a time: who moves the arm now, how it is stopped, and where the arm is afterwards.

Why its own piece: a plan from a voice command, a held jog key and a fingertip jog all take the arm the same
way here: one asyncio task (``motion``) that the stops cancel, running the executor (``console.execution``),
whose frames all go through the link's one streamer thread. Stopping is synchronous (``hard_stop``: the
executor and the link halt in the call, before anything else runs), and afterwards the pose is read back
from the board, because a stop holds the servos where the firmware's interpolation was, a little short of
the last setpoint.

What this part does not decide: whether a command may run (the dispatcher asks ``refusal()`` first) and what
a stop means for queued commands (the engine facade drops them).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from console.arm import servo
from console.arm.plan import Plan
from console.arm.model import ArmModel
from console.arm.undo import MotionHistory
from console.engine.link_supervisor import LinkSupervisor
from console.engine.reporting import StatePublisher
from console.execution import Executor, Progress, Tracker
from console.state import JOINTS

#: How long a halt waits for the motion task to wind down.
HALT_WAIT_S = 1.0
#: After a stop, the board is asked where it holds once its last frame had time to arrive.
RESYNC_DELAY_S = 0.05


class MotionControl:
    """Owns the executor and the motion task. ``source`` says who moves: voice, script, keyboard, jog, jog_tip."""

    def __init__(self, publisher: StatePublisher, links: LinkSupervisor, frame_s: float,
                 on_motion_end: Callable[[], None]) -> None:
        self.publisher = publisher
        self.state = publisher.state
        self.links = links
        self.frame_s = frame_s
        self.model: ArmModel | None = None
        self.executor: Executor | None = None
        self.task: asyncio.Task[Any] | None = None
        self.source: str | None = None  # "voice" | "script" | "keyboard" | "jog" | "jog_tip"
        self.tracker: Tracker | None = None  # the held key's tracker while a jog runs
        self.jog_waiters: list[asyncio.Future[bool]] = []
        self._on_motion_end = on_motion_end
        self.closing = False
        #: Why the latest motion failed (the board stalled, refused it, or does not hold what was sent);
        #: None when it completed or was only stopped.
        self.failure: str | None = None
        #: Where the arm was before each motion (what undo goes back to).
        self.history = MotionHistory()

    # ------------------------------------------------------------------ the link

    def attach(self) -> None:
        """A new link is up: a new executor on it, reporting every frame it sends."""
        assert self.links.link is not None and self.model is not None
        self.executor = Executor(self.links.link, self.model, frame_s=self.frame_s, on_frame=self.publisher.frame)

    def detach(self) -> None:
        self.executor = None

    def refusal(self) -> str | None:
        """Why motion cannot be accepted now, or None (one vocabulary for the engine, the TUI and scripts)."""
        if self.state.estopped:
            return "emergency-stopped: say or press resume first"
        if self.links.link is None or self.executor is None:
            return "the link is down: connect to the arm first"
        if not self.links.up:
            return f"the link is {self.links.state_name}: motion waits for it to come up"
        if self.links.stalled:
            return "the board stopped answering: motion waits until it answers again"
        return None

    # ------------------------------------------------------------------ who moves

    @property
    def moving(self) -> bool:
        return self.task is not None and not self.task.done()

    def joining(self, kind: str) -> bool:
        """Is a held key of this kind ("jog" joints, "jog_tip" fingertip) moving, so a press joins it?"""
        return self.tracker is not None and self.source == kind and self.moving

    async def finished(self) -> None:
        """Wait until no motion runs (each motion, whatever started it, has the arm to itself)."""
        while self.moving:
            assert self.task is not None
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.shield(self.task)
            await asyncio.sleep(0)

    def _begin(self, task: asyncio.Task[Any], source: str, goal: Any) -> None:
        self.task, self.source = task, source
        if goal is not None:
            self.state.targets = tuple(float(v) for v in goal)
        self.state.moving = True
        self.publisher.publish()

    def _end(self, task: asyncio.Task[Any]) -> None:
        """Clear the moving flags, unless a newer motion already took over."""
        if self.task is task:
            self.source = None
            self.state.moving = False
            self.state.progress = None
            self._on_motion_end()

    async def _own(self, coro: Any, name: str, source: str, goal: Any,
                   remember: bool = True) -> tuple[bool, asyncio.Task[Any]]:
        """Run ``coro`` as the motion task (what stops cancel): whether it completed, and the task.

        ``remember``: note where the arm is now in ``history`` (what undo goes back to); undo itself does not.
        """
        await self.finished()  # defensive: one motion at a time, whatever the timing
        if remember:
            self.history.remember(self.state.joints, self.state.holding, name)
        task = asyncio.create_task(coro, name=name)
        self._begin(task, source, goal)
        try:
            return bool(await asyncio.shield(task)), task
        except asyncio.CancelledError:
            if not task.done():
                raise
            return False, task
        finally:
            self._end(task)

    # ------------------------------------------------------------------ plans

    async def run_plan(self, plan: Plan, name: str, source: str, remember: bool = True) -> bool:
        """Play a checked plan; True when it completed and the board holds its end (``failure`` says why
        not, when it was not only stopped). ``UnsafePlan`` (nothing moved) is raised."""
        final = _final_joints(plan)
        self.failure = None
        completed, task = await self._own(self._run_executor(plan), f"motion {name}", source, final, remember)
        if completed:
            completed = await self.confirm_on_board()  # interrupted: the post-stop resync reads the board
        if completed and final is not None and self.task is task:  # no newer motion took over meanwhile
            self.publisher.show_pose(final)
        if completed and plan.holding_after is not None:
            self.state.holding = plan.holding_after
        self.publisher.publish(now=True)
        return completed

    async def _run_executor(self, plan: Plan) -> bool:
        assert self.executor is not None
        executor = self.executor
        try:
            result = await executor.run(plan, self._on_progress)
        except asyncio.CancelledError:
            with contextlib.suppress(Exception):
                executor.stop()
            return False
        return result and not (self.state.estopped or executor.stopped)

    def _on_progress(self, progress: Progress) -> None:
        """Executor progress: the label, the fraction of the pass, which step of how many, which loop pass."""
        view = {"label": progress.label, "fraction": round(progress.fraction, 4), "step": progress.step_index + 1,
                "steps": progress.step_count, "loop": progress.loop}
        self.state.progress = view
        self.publisher.emit("progress", **view)

    async def confirm_on_board(self) -> bool:
        """After a motion that sent all its frames: True when the board holds what was sent last.

        "Done" is what the board reports, not what was written: once every frame is acknowledged, a fresh
        STATUS must show the last targets written (to the microsecond). Otherwise the motion failed
        (``failure`` says how) and the state shows where the board really is. The SSC-32 has no targets in
        its status; its session confirms each move with QP itself, so the wire is shown as before.
        """
        wire = await self.links.settled_wire()
        if self.failure is not None:
            return False  # the board refused or stalled while the last frames drained
        status = await self.links.board_status(timeout=1.0)
        targets = getattr(status, "targets", None)
        if status is not None and targets is None:
            if wire:
                self.publisher.show_pulses(wire)
            return True
        if status is None:
            self.failure = "the board did not say where it is after the motion"
        elif wire and any(abs(int(t) - int(w)) > 1 for t, w in zip(targets, wire)):
            self.failure = "the board does not hold what was sent: " + _differences(self.model, targets, wire)
        if self.failure is not None:
            self.publisher.fail(self.failure)
            await self.adopt_board_pose()
            return False
        if wire:
            self.publisher.show_pulses(wire)
        return True

    def fail(self, reason: str) -> None:
        """The board cannot be carrying out the motion in progress: it ends now, failed with ``reason``."""
        if self.moving:
            self.failure = reason
            self.hard_stop(hold=True)

    # ------------------------------------------------------------------ held keys

    async def follow(self, tracker: Tracker, kind: str, goal: Any, label: str, done: asyncio.Future[bool]) -> None:
        """Stream a held key's tracker until it arrives or is halted; presses meanwhile ``retarget`` it.

        ``done`` and the futures of every press that joined resolve with the outcome.
        """
        assert self.executor is not None
        self.tracker, self.jog_waiters = tracker, [done]
        self.failure = None
        ok, _ = await self._own(self._follow(self.executor, tracker), label, kind, goal)
        if tracker.problem:
            self.publisher.reject(label, f"stopped before {tracker.problem}", "keyboard")
        if ok:
            ok = await self.confirm_on_board()
        elif self.failure is not None:
            self.publisher.reject(label, self.failure, "keyboard")
        if ok and kind == "pulse":
            # Raw frames carry no angles: the joints shown (and planned from next) are what the pulses the
            # board confirmed mean, so "go home" after calibrating starts where the servos are going.
            self.adopt_pulses(servo.pulses_by_channel(self.model, self.state.pulses_us))
        self.publisher.publish(now=True)
        waiters = self.jog_waiters if self.tracker is tracker else [done]
        for waiter in waiters:
            if not waiter.done():
                waiter.set_result(ok)
        if self.tracker is tracker:
            self.tracker, self.jog_waiters = None, []

    async def _follow(self, executor: Executor, tracker: Tracker) -> bool:
        try:
            return await executor.follow(tracker)
        except asyncio.CancelledError:
            with contextlib.suppress(Exception):
                executor.stop()
            return False

    def retarget(self, goal: Any, joints: Any, done: asyncio.Future[bool]) -> None:
        """A press joins the held key's motion: its tracker heads for ``goal`` (``joints`` shown as targets);
        ``done`` resolves with the held motion's outcome."""
        assert self.tracker is not None
        self.tracker.retarget(goal)
        self.jog_waiters.append(done)
        self.state.targets = tuple(float(v) for v in joints)
        self.publisher.publish()

    # ------------------------------------------------------------------ stopping

    def hard_stop(self, hold: bool = True) -> None:
        """The synchronous part of every stop: the executor, and with ``hold`` the link, halt in this call."""
        if self.executor is not None:
            with contextlib.suppress(Exception):
                self.executor.stop()
        if hold and self.links.link is not None:
            with contextlib.suppress(Exception):
                self.links.link.stop()
        if self.moving:
            assert self.task is not None
            self.task.cancel()

    async def halt(self, hold: bool = True) -> None:
        """Stop the motion in progress and wait (briefly) for its task to end."""
        self.hard_stop(hold)
        task = self.task
        if task is not None and not task.done():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(task), HALT_WAIT_S)

    async def resync_after_stop(self) -> None:
        """After a stop the board holds where its interpolation was, a little short of the last setpoint:
        read that back so the state (and the next motion's start) is where the arm really is."""
        await asyncio.sleep(RESYNC_DELAY_S)
        if self.links.link is None or self.state.moving or self.closing:
            return
        await self.adopt_board_pose()
        self.publisher.publish(now=True)

    async def adopt_board_pose(self) -> None:
        """Start from where the board says the servos are, so the next move does not assume a pose."""
        pulses = await self.links.board_pulses(timeout=1.0)
        if pulses is None or self.state.moving:
            return  # no answer, or a new motion started meanwhile: it owns the picture now
        self.adopt_pulses(pulses)

    def adopt_pulses(self, pulses: Sequence[int]) -> None:
        """Show (and plan the next motion from) the joints that the board's pulses (by channel) mean.

        Each channel the board drives is taken as it is, even outside the joint limits (raw-pulse moves to
        the end stops end there; the planner lets a motion leave such a pose, see safety.first_unsafe). A
        channel whose output is off (0 us: limp, never started) tells nothing: its joint keeps the angle
        assumed so far (the model's home pose before any motion).
        """
        assert self.model is not None
        if len(pulses) != len(JOINTS) or not any(pulses):
            return
        board = servo.pulses_to_joints(self.model, pulses)
        joints = tuple(float(b) if pulses[spec.channel] else float(q)
                       for spec, b, q in zip(self.model.joints, board, self.state.joints))
        shown = [p if p else w for p, w in zip(pulses, servo.joints_to_pulses(self.model, list(joints)))]
        self.state.targets = joints
        self.publisher.show_pose(joints, shown)


def _differences(model: ArmModel | None, held: Any, sent: Any) -> str:
    """'base 1500 us (sent 1600)' for each channel where the board's targets differ from those written."""
    names = {spec.channel: spec.name for spec in model.joints} if model is not None else {}
    parts = [f"{names.get(ch, f'channel {ch}')} {int(h)} us (sent {int(w)})"
             for ch, (h, w) in enumerate(zip(held, sent)) if abs(int(h) - int(w)) > 1]
    return ", ".join(parts)


def _final_joints(plan: Plan) -> np.ndarray | None:
    """Where the plan ends (None for a plan that loops until stopped: it has no end)."""
    if plan.loop_steps:
        return None
    for step in reversed(plan.steps):
        if len(step.trajectory.joints):
            return np.asarray(step.trajectory.joints[-1], dtype=float)
    return None
