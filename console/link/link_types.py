"""What the serial link reports: its state, its counters, its events, and the sentence for a port that fails.

These are the values the engine, the TUI's link panel and the tests read; they hold no I/O and no threads, so
they live apart from the sessions that fill them in (``console.link.serial_link`` re-exports them).
"""

from __future__ import annotations

import errno
import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from console.errors import UserError

RTT_HISTORY = 60  # samples the link panel draws as a sparkline
RTT_WINDOW = 500  # samples behind p50/p95


class LinkState(str, Enum):
    """Where the link stands. The values are what the state and the link panel show."""

    DISCONNECTED = "disconnected"  # no port open (never opened, or it vanished)
    CONNECTING = "connecting"  # port open, the board has not answered yet
    UP = "up"  # the board answers
    DEGRADED = "degraded"  # the board answers, but frames were lost, refused or corrupted recently


@dataclass
class LinkStats:
    """Counters of the wire since the link was created; ``to_dict()`` is what the engine publishes.

    The counters are changed by the loop and by the streamer thread; the sessions hold their lock for that.
    """

    bytes_out: int = 0
    bytes_in: int = 0
    frames_out: int = 0  # every frame or line written, retries included
    frames_in: int = 0  # every valid frame or reply read
    acks: int = 0
    naks: int = 0
    retries: int = 0
    timeouts: int = 0
    superseded: int = 0  # unacknowledged motion frames made obsolete by a newer one (not resent)
    coalesced: int = 0  # setpoints replaced by a newer one before they were sent (latest wins)
    crc_errors: int = 0
    decode_errors: int = 0  # bad length, unknown type, wrong payload size, malformed SSC-32 replies
    noise_bytes: int = 0
    late_acks: int = 0  # ACKs for frames no longer waited for (already retried, superseded or duplicates)
    late_replies: int = 0  # SSC-32 answers that came after their question timed out (dropped, not trusted)
    protocol_errors: int = 0  # answers naming a SEQ that was never sent
    stalls: int = 0  # times the board fell silent with frames unanswered (motion stopped each time)
    discarded: int = 0  # setpoints asked while the board was stalled: never sent
    stream_fallbacks: int = 0  # streamed frames the loop wrote: the board was slow to answer (window full)
    reconnects: int = 0
    #: When the last stop left for the wire (``time.monotonic()``): what "stop -> wire" is measured against.
    stop_written_at: float | None = None
    rtt_last_ms: float | None = None
    rtt_history: deque[float] = field(default_factory=lambda: deque(maxlen=RTT_HISTORY))
    #: The last ``RTT_WINDOW`` round trips (ms), behind the percentiles (benchmarks read them too).
    rtt_samples: deque[float] = field(default_factory=lambda: deque(maxlen=RTT_WINDOW), repr=False)
    #: The reader thread records round trips while the loop reads them: iterating a deque that another
    #: thread appends to raises ("deque mutated during iteration"), so both sides copy under this lock.
    _rtt_lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def record_rtt(self, ms: float) -> None:
        with self._rtt_lock:
            self.rtt_last_ms = ms
            self.rtt_history.append(ms)
            self.rtt_samples.append(ms)

    def rtt_percentile(self, q: float) -> float | None:
        """The ``q`` quantile (0 < q < 1) of the recent round trips, interpolated between samples; None if none."""
        with self._rtt_lock:
            samples = list(self.rtt_samples)
        if len(samples) < 2:  # statistics.quantiles wants two points (Python < 3.13)
            return samples[0] if samples else None
        return statistics.quantiles(samples, n=100, method="inclusive")[round(q * 100) - 1]

    @property
    def rtt_p50_ms(self) -> float | None:
        return self.rtt_percentile(0.50)

    @property
    def rtt_p95_ms(self) -> float | None:
        return self.rtt_percentile(0.95)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            name: getattr(self, name)
            for name in (
                "bytes_out", "bytes_in", "frames_out", "frames_in", "acks", "naks", "retries", "timeouts",
                "superseded", "coalesced", "crc_errors", "decode_errors", "noise_bytes", "late_acks",
                "late_replies", "protocol_errors", "stalls", "discarded", "stream_fallbacks", "reconnects",
            )
        }
        out["rtt_last_ms"] = _round(self.rtt_last_ms)
        out["rtt_p50_ms"] = _round(self.rtt_p50_ms)
        out["rtt_p95_ms"] = _round(self.rtt_p95_ms)
        with self._rtt_lock:
            history = list(self.rtt_history)
        out["rtt_history_ms"] = [round(v, 2) for v in history]
        return out


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


@dataclass(frozen=True)
class LinkEvent:
    """What the link tells its listener.

    ``type`` is ``"state"`` (data: state, previous, reason), ``"status"`` (data: status, a
    ``protocol.Status`` or ``Ssc32Status``), ``"confirmed"`` (SSC-32: the move is done; data: pulses) or
    ``"fault"`` (data: kind, detail) for something worth a line in the error log.
    """

    type: str
    data: dict[str, Any]
    t: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class Ssc32Status:
    """What polling a stock SSC-32 tells: the pulses it outputs (to 10 us) and whether a move is running."""

    pulses: tuple[int, ...]
    moving: bool

    def to_json(self) -> dict[str, Any]:
        return {"pulses": list(self.pulses), "moving": self.moving}


def port_error(url: str, exc: BaseException) -> UserError:
    """A sentence naming the port and the likely fix, for an open that failed."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.EACCES or "Permission denied" in text:
        return UserError(
            f"cannot open serial port {url}: permission denied. Add your user to the 'dialout' group "
            "(sudo usermod -aG dialout $USER, then log out and in again), or run with --sim to use the "
            "simulated arm."
        )
    if code == errno.ENOENT or "No such file" in text:
        return UserError(
            f"serial port {url} does not exist. Is the arm plugged in? List the ports with "
            "`armconsole ports`, set [link] port in the config (or --port), or run with --sim."
        )
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or "exclusively lock" in text:
        return UserError(
            f"serial port {url} is busy: another program (a serial terminal, ModemManager) holds it. "
            "Close it and try again."
        )
    return UserError(f"cannot open serial port {url}: {text}. Check the cable and `armconsole ports`, or use --sim.")
