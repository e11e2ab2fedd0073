"""Session log size: bytes per simulated hour of a busy console, through the real recorder.

The engine's event rates, synthesized in simulated time (no hour of waiting): while the arm moves, 50 frames
and 50 progress updates a second, `state` at 10 Hz, `link` once a second with its counters and a 60-sample RTT
history that slides by 50 samples; the state's targets fixed per motion (where it goes); the microphone level at 15 Hz while listening; a spoken command every
10 s (partials, final, intent, plan, done). The events go through ``SessionRecorder`` exactly as the engine
hands them over (its thinning on the loop side, its delta encoder and writer thread), into a real file.
Printed: MB per hour for a few mixes of moving and idle, and what the same events would take written whole.

    python benchmarks/session_log_size.py [--minutes 10]

The issue's budget is about 20 MB an hour.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from console.config import Config  # noqa: E402
from console.events import Event  # noqa: E402
from console.session import store  # noqa: E402
from console.session.recorder import SessionRecorder  # noqa: E402

JOINTS = ("base", "shoulder", "elbow", "wrist", "wrist_rotate", "gripper")


def events(seconds: float, moving_share: float, listening: bool):
    """The engine's events for ``seconds`` of simulated time, in order (t, type, data)."""
    frame = 0.02
    stats = {k: 0 for k in ("bytes_out", "bytes_in", "frames_out", "frames_in", "acks", "naks", "retries",
                            "timeouts", "superseded", "coalesced", "crc_errors", "decode_errors", "noise_bytes",
                            "late_acks", "protocol_errors", "stalls", "discarded", "reconnects")}
    history: list[float] = []
    steps = int(seconds / frame)
    for i in range(steps):
        t = i * frame
        moving = (t % 10.0) < 10.0 * moving_share
        goal = [round(10.0 * j + int(t // 10.0) % 7, 3) for j in range(6)]  # one target per motion
        if moving:
            q = [30 * math.sin(t * 0.7 + j) for j in range(6)]
            pulses = {name: int(1500 + 10 * v) for name, v in zip(JOINTS, q)}
            yield t, "frame", {"pulses_us": pulses}
            yield t, "progress", {"label": "move", "fraction": round((t % 10.0) / 10.0, 4), "step": 1, "steps": 1,
                                  "loop": 0}
            stats["frames_out"] += 1
            stats["bytes_out"] += 20
            stats["acks"] += 1
            stats["frames_in"] += 1
            stats["bytes_in"] += 10
            history = (history + [round(2.5 + (i % 7) * 0.13, 2)])[-60:]
        if i % 5 == 0 and moving:
            yield t, "state", {"joints": [round(v, 3) for v in q], "targets": goal,
                               "pulses_us": pulses, "tip": {"x": round(200 + q[0], 2), "y": round(q[1], 2),
                                                            "z": round(100 + q[2], 2), "pitch": round(q[3], 2)},
                               "moving": True, "estopped": False, "holding": False, "speed_percent": 50,
                               "recording": None}
        if listening and i % 3 == 0:
            yield t, "level", {"dbfs": round(-50 + 10 * math.sin(t), 1)}
        if i % 50 == 0:
            link = dict(stats, rtt_last_ms=history[-1] if history else None, rtt_p50_ms=2.7, rtt_p95_ms=4.9,
                        rtt_history_ms=list(history))
            yield t, "link", {"state": "up", "stats": link, "port": "/dev/ttyUSB0", "board": "binary"}
        if i % 500 == 0:
            for word in ("turn", "turn the", "turn the base", "turn the base left"):
                yield t, "transcript", {"kind": "partial", "text": word, "confidence": 0.0}
            yield t, "transcript", {"kind": "final", "text": "turn the base left", "confidence": 0.93,
                                    "rejected": None}
            yield t, "intent", {"name": "jog", "slots": {"joint": "base", "direction": "left", "degrees": 15},
                                "confidence": 0.93, "source": "voice", "text": "turn the base left"}
            yield t, "plan", {"description": "turn the base 15 degrees left", "steps": ["base"]}
            yield t, "done", {"text": "turn the base left", "ok": True}


async def measure(seconds: float, moving_share: float, listening: bool, folder: Path) -> tuple[int, int]:
    """(bytes in the log, bytes the same events take as whole JSON lines)."""
    config = Config()
    config.session.max_mb = 100000
    config.session.keep = 100000
    head = store.header(config, started=time.time(), t0=0.0, pid=len(list(folder.iterdir())) + 1, port=None,
                        sim=True)
    recorder = SessionRecorder(config.session, head, loop=asyncio.get_running_loop(), report=print, folder=folder)
    assert recorder.open()
    whole = 0
    for t, type_, data in events(seconds, moving_share, listening):
        whole += len(json.dumps({"type": type_, "t": round(t, 4), **data})) + 1
        recorder(Event(type_, t, data))
        while recorder.backlog > 2000:
            await asyncio.sleep(0.001)
    await asyncio.to_thread(recorder.close)
    assert recorder.dropped == 0 and recorder.failed is None
    return recorder.path.stat().st_size, whole


async def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="simulated minutes per mix (scaled to 1 h)")
    args = parser.parse_args()
    seconds = args.minutes * 60
    scale = 3600 / seconds
    with tempfile.TemporaryDirectory() as tmp:
        print(f"simulated {args.minutes:g} min per mix, scaled to one hour")
        print(f"{'mix':<42} {'log MB/h':>9} {'whole MB/h':>11}")
        for label, share, listening in (("arm moving all the time, listening", 1.0, True),
                                        ("arm moving all the time, not listening", 1.0, False),
                                        ("moving 30 % of the time, listening", 0.3, True),
                                        ("idle, listening", 0.0, True)):
            size, whole = await measure(seconds, share, listening, Path(tmp))
            print(f"{label:<42} {size * scale / 1e6:>9.1f} {whole * scale / 1e6:>11.1f}")


if __name__ == "__main__":
    asyncio.run(main())
