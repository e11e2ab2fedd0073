"""What the arm should do next, waiting for the wire: the link's send queue.

The engine asks (``ArmLink.send_targets``, ``stop``, ``limp``, a streamed frame that could not be written at
once); the session of the open port takes from here whenever the wire may carry a frame. The queue outlives
sessions: what was asked while the port was gone is sent when it comes back. Its rules:

- **Stop and limp jump every queue** (``urgent``, in the order asked) and throw away a setpoint not yet
  written. A stop asked for while the port is gone is sent first when it returns: it is never lost.
- **Setpoints coalesce**: at most one waits, the latest asked (``coalesced`` counts the others), so a slow
  wire cannot build a backlog of stale targets.
- **SET_TARGETS leave in the order they were asked for.** Every setpoint gets a stamp when it is asked, on
  whichever thread asks (the loop, or the streamer thread for a planned motion). Two threads write to the
  port (the session's writer thread and the streamer thread), so the order frames reach the wire is not by
  itself the order they were asked in: a setpoint the loop took off this queue could otherwise follow a newer
  one the streamer wrote in the meantime, and the firmware would apply the older one last. The session
  therefore asks ``may_write(stamp)`` and reports ``wrote(stamp)`` inside its wire lock, in the same
  critical section as the write; a setpoint asked before the last one written is dropped (``coalesced``).
- **Restating after a reconnect** (``restate``): the board may have restarted or held the arm, so the last
  motion command is said again; repeating it is safe whichever it was (targets are idempotent, a repeated
  stop or limp only holds or relaxes an arm already told to).
- **What the arm was last told is the newest request by stamp** (``record``), stops and limps included. A
  streamed frame is recorded only as the session writes it (under the wire lock, after the checks that may
  drop it: a stop, a stall, a newer frame), never when the streamer asks: a streamer thread descheduled
  across a stop would otherwise make a reconnect restate the cancelled frame instead of the stop.

Threads: ``streamed()`` runs in the streamer thread; ``may_write``/``wrote``/``record`` under the session's
wire lock (``record`` also on the loop, so it has a small lock of its own); everything else on the event loop.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import deque
from dataclasses import dataclass

from console.link import protocol
from console.link.link_types import RTT_WINDOW, LinkStats

STOP = "stop"
LIMP = "limp"


@dataclass(frozen=True)
class QueuedTargets:
    """One SET_TARGETS asked for: pulses by channel, the move time, when it was asked, and its place in line."""

    pulses: tuple[int, ...]
    move_ms: int
    asked_at: float  # time.monotonic(): the asked -> written latency starts here
    stamp: int  # increasing in the order setpoints were asked, whichever thread asked

    @property
    def message(self) -> protocol.SetTargets:
        return protocol.SetTargets(self.pulses, self.move_ms)


class SendQueue:
    """The urgent commands, the one waiting setpoint, and what the arm was last told to do."""

    def __init__(self, stats: LinkStats) -> None:
        self.stats = stats
        self.urgent: deque[str] = deque()  # STOP / LIMP, in the order asked
        self.setpoint: QueuedTargets | None = None  # latest wins
        self.last_motion: str | None = None  # "targets" | STOP | LIMP: what to say again on reconnect
        # The latest targets asked for (re-sent after a reconnect), by channel; None after a stop or limp.
        self.current_targets: list[int] | None = None
        self.current_move_ms = 0
        self.latency_ms: deque[float] = deque(maxlen=RTT_WINDOW)  # asked -> written, per setpoint
        self._stamps = itertools.count(1)  # next() is atomic under the GIL: safe from both threads
        self._written = 0  # stamp of the newest SET_TARGETS written; only touched under the wire lock
        self._recorded = 0  # stamp of the request last_motion names
        self._record_lock = threading.Lock()  # record() runs on the loop and in the streamer's thread

    # --- asking (the engine's side) ------------------------------------------------------------------

    def ask_targets(self, pulses: tuple[int, ...], move_ms: int) -> None:
        """A setpoint from the loop; it replaces one not yet written."""
        self._offer(self._new_setpoint(pulses, move_ms))

    def streamed(self, pulses: tuple[int, ...], move_ms: int) -> QueuedTargets:
        """A frame of a planned motion, asked in the streamer thread: stamped now, its place in the wire
        order. Not yet recorded as what the arm was told: only once it is known to go out (``record``)."""
        return self._stamped(pulses, move_ms)

    def fallback(self, setpoint: QueuedTargets) -> None:
        """A streamed frame the streamer could not write (window full, no port): the loop's sender takes it.

        Dropped when a later frame of the stream already went out (the streamer went on while this one
        waited for the loop), so it can never be written after it. Recorded as what the arm was told only when
        the session writes it (``record``): dropped meanwhile (a stop, a stall), it never was.
        """
        if not self.may_write(setpoint.stamp):  # the wire lock re-checks; this only saves a useless wake-up
            self.stats.coalesced += 1
            return
        self._offer(setpoint)

    def ask_stop(self) -> None:
        self._ask_urgent(STOP)

    def ask_limp(self) -> None:
        self._ask_urgent(LIMP)

    def _ask_urgent(self, kind: str) -> None:
        self.setpoint = None
        with self._record_lock:
            self._recorded = next(self._stamps)
            self.current_targets = None
            self.last_motion = kind
        if kind not in self.urgent:
            self.urgent.append(kind)

    def record(self, setpoint: QueuedTargets) -> None:
        """``setpoint`` is what the arm was last told, unless a newer request (a later frame, a stop) is."""
        with self._record_lock:
            if setpoint.stamp < self._recorded:
                return
            self._recorded = setpoint.stamp
            self.current_targets = list(setpoint.pulses)
            self.current_move_ms = setpoint.move_ms
            self.last_motion = "targets"

    def _new_setpoint(self, pulses: tuple[int, ...], move_ms: int) -> QueuedTargets:
        """A setpoint asked on the loop: recorded at once (a stop asked later is newer and wins)."""
        setpoint = self._stamped(pulses, move_ms)
        self.record(setpoint)
        return setpoint

    def _stamped(self, pulses: tuple[int, ...], move_ms: int) -> QueuedTargets:
        return QueuedTargets(tuple(pulses), int(move_ms), time.monotonic(), next(self._stamps))

    def _offer(self, setpoint: QueuedTargets) -> None:
        """Latest asked wins: the waiting setpoint is replaced only by a newer one."""
        waiting = self.setpoint
        if waiting is not None:
            self.stats.coalesced += 1
            if waiting.stamp > setpoint.stamp:
                return
        self.setpoint = setpoint

    # --- taking (the session's side) -----------------------------------------------------------------

    @property
    def pending(self) -> bool:
        """Something asked for has not been written yet."""
        return bool(self.urgent) or self.setpoint is not None

    def take_urgent(self) -> str | None:
        return self.urgent.popleft() if self.urgent else None

    def put_back_urgent(self, kind: str) -> None:
        """A stop or limp whose write failed goes first again, once."""
        if kind not in self.urgent:
            self.urgent.appendleft(kind)

    def take_setpoint(self) -> QueuedTargets | None:
        setpoint, self.setpoint = self.setpoint, None
        if setpoint is not None:
            self.latency_ms.append((time.monotonic() - setpoint.asked_at) * 1000)
        return setpoint

    def put_back(self, setpoint: QueuedTargets) -> None:
        """A setpoint whose write failed waits again, unless a newer one was asked meanwhile."""
        if self.setpoint is None and self.current_targets == list(setpoint.pulses):
            self.setpoint = setpoint

    def requeue(self, message: protocol.Message, setpoint: QueuedTargets | None) -> None:
        """A motion message that never got through goes back in line, to be sent as a fresh frame."""
        if isinstance(message, protocol.Stop):
            self.put_back_urgent(STOP)
        elif isinstance(message, protocol.Limp):
            self.put_back_urgent(LIMP)
        elif isinstance(message, protocol.SetTargets) and setpoint is not None:
            self.put_back(setpoint)

    def restate(self) -> None:
        """After (re)connecting, say again what the arm should be doing (see the module docstring)."""
        if self.pending:
            return  # something newer is queued: it goes first anyway
        if self.last_motion == "targets" and self.current_targets is not None:
            self.setpoint = self._new_setpoint(tuple(self.current_targets), self.current_move_ms)
        elif self.last_motion in (STOP, LIMP):
            self.urgent.append(self.last_motion)

    # --- the wire order (caller holds the session's wire lock) ---------------------------------------

    def may_write(self, stamp: int) -> bool:
        """Whether a setpoint with this stamp may go out: none asked after it was written yet."""
        return stamp >= self._written

    def wrote(self, stamp: int) -> None:
        self._written = max(self._written, stamp)
