"""The host's own floor for a 50 Hz setpoint stream: a bare process on absolute 20 ms deadlines.

tui_benchmark runs this beside the console while it measures the streamer thread, for as long. The probe
shares nothing with the console (no GIL, no event loop, no renders): it sleeps to each deadline, writes a
frame's worth of bytes to /dev/null and notes the time, with the frame writer's scheduling (SCHED_FIFO, or
else nice -10) where the kernel allows it. Its jitter is what the machine itself gives a process that does
nothing else at that moment, so

* the streamer's p99 well above the probe's is the console's own doing (the GIL, a render, a collection),
  and a sender process of its own (issue 10) could win back the difference;
* the streamer's p99 near the probe's is the host's: no design inside the console can go below it.

    python benchmarks/deadline_probe.py [SECONDS]    # one JSON line: n, p50, p99, max (ms), scheduling

Without SECONDS it runs until SIGTERM (tui_benchmark stops it when its stream phase ends).
"""

from __future__ import annotations

import json
import itertools
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.stats import percentile  # noqa: E402
from console import priority  # noqa: E402

PERIOD_S = 0.02
FRAME_BYTES = 20  # a binary setpoint frame for six servos is about this long


def probe(seconds: float | None) -> tuple[list[float], str]:
    """Deviation of each interval between two writes from 20 ms, in ms (``seconds`` None: until SIGTERM),
    and the scheduling the probe got (``priority.schedule_for_deadlines``: the frame writer's)."""
    stopped = False

    def stop(_signum: int, _frame: object) -> None:
        nonlocal stopped
        stopped = True

    signal.signal(signal.SIGTERM, stop)
    # what the frame writer gets, whatever the kernel permits: the comparison holds either way
    scheduling = priority.schedule_for_deadlines()
    sink = os.open(os.devnull, os.O_WRONLY)
    frame = b"\x00" * FRAME_BYTES
    start = time.monotonic() + PERIOD_S
    written: list[float] = []
    frames = itertools.count() if seconds is None else range(int(seconds / PERIOD_S))
    for i in frames:
        if stopped:
            break
        deadline = start + i * PERIOD_S
        while (left := deadline - time.monotonic()) > 0:
            time.sleep(left)
        os.write(sink, frame)
        written.append(time.monotonic())
    os.close(sink)
    return [abs(b - a - PERIOD_S) * 1000.0 for a, b in zip(written, written[1:])], scheduling


def summary(jitter_ms: list[float], scheduling: str) -> dict[str, float | int | str]:
    return {"n": len(jitter_ms), "p50": percentile(jitter_ms, 0.5), "p99": percentile(jitter_ms, 0.99),
            "max": max(jitter_ms, default=float("nan")), "scheduling": scheduling}


if __name__ == "__main__":
    print(json.dumps(summary(*probe(float(sys.argv[1]) if len(sys.argv) > 1 else None))), flush=True)
