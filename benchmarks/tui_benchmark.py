"""TUI benchmark: UI frame time with the TUI, engine and simulated arm all running, plus jitter and CPU.

One run, one process, one asyncio loop, as in `armconsole`: the real ArmConsoleApp (Textual's headless
driver, so it lays out and renders every frame but writes to no terminal) on the real Engine, which drives
the real simulated arm (firmware/build/armsim). Printed:

* UI frame time: from the start of a panel repaint (state -> every panel) until Textual has laid out and
  rendered the screen (``call_after_refresh``), p50 / p95 / max, and the repaint rate, while the arm moves
  (50 Hz frames, 10 Hz state events, link statistics) and the recognizer decodes live-paced audio;
* setpoint-stream jitter at 50 Hz during the same motions (the engine benchmark's measure, here with the
  TUI repainting on the same loop), p50 / p99 / max, for planned motions and a held jog key, both at the wire
  (the write times of the link's one streamer thread);
* the host's floor during those motions: a bare process on the same 20 ms deadlines beside the console
  (benchmarks/deadline_probe.py), so that one run tells the console's share of the jitter from the machine's;
* CPU of the console process (all threads) and armsim, % of one core: idle, and idle-listening (the
  recognizer fed live-paced room noise), with the TUI up.

    python benchmarks/tui_benchmark.py [--seconds 8] [--size 120x40] [--refresh-hz 25]

Goals: jitter p99 <= 2 ms and max <= 5 ms for plans and held jog (issue 10), idle-listening CPU <= 15 % of
one core; the UI should repaint within
one refresh period (40 ms at 25 Hz). The engine-only figures come from benchmarks/engine_benchmark.py,
whose measuring helpers this script reuses.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.engine_benchmark import (  # noqa: E402
    log_handovers,
    measure_cpu,
    planned_phase,
    report_jitter,
    report_planned,
    room_noise_wav,
    stream_phase,
)
from benchmarks.stats import percentile  # noqa: E402
from console.config import Config  # noqa: E402
from console.engine import Engine  # noqa: E402
from console.tui.app import ArmConsoleApp  # noqa: E402


class MeasuredApp(ArmConsoleApp):
    """The console app, timing each repaint until Textual has rendered it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.frame_ms: list[float] = []
        self.measuring = False

    def _repaint(self) -> None:
        before, started = self.repaints, time.perf_counter()
        super()._repaint()
        if self.measuring and self.repaints > before:
            self.call_after_refresh(lambda: self.frame_ms.append((time.perf_counter() - started) * 1000.0))


async def start_deadline_probe() -> asyncio.subprocess.Process:
    """benchmarks/deadline_probe.py in a process of its own, until ``stop_deadline_probe``."""
    return await asyncio.create_subprocess_exec(sys.executable, str(REPO / "benchmarks" / "deadline_probe.py"),
                                                stdout=asyncio.subprocess.PIPE)


async def stop_deadline_probe(probe: asyncio.subprocess.Process) -> dict:
    probe.send_signal(signal.SIGTERM)
    out, _ = await probe.communicate()
    return json.loads(out)


async def main(seconds: float, size: tuple[int, int], refresh_hz: float) -> None:
    config = Config()
    config.voice.listen = "off"
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["XDG_CONFIG_HOME"] = os.environ["XDG_DATA_HOME"] = tmp  # no user themes or poses
        config.poses.file = str(Path(tmp) / "poses.toml")
        noise = room_noise_wav(Path(tmp) / "room.wav", seconds * 4 + 10)
        log_handovers()
        engine = Engine(config, listen="off", interactive=False)
        app = MeasuredApp(engine, demo=False, refresh_hz=refresh_hz)
        async with app.run_test(size=size) as pilot:
            deadline = time.monotonic() + 20
            while not (app.engine_started and engine.state.link.up):
                if time.monotonic() > deadline:
                    raise SystemExit("the simulated arm did not come up (make -C firmware virtual)")
                await pilot.pause(0.1)
            print(f"TUI {size[0]}x{size[1]} (headless driver) + engine + simulated arm ({engine.state.link.port}, "
                  f"{engine.state.link.baud} baud), refresh {app.refresh_hz:g} Hz, Python {sys.version.split()[0]}, "
                  f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")

            idle_console, idle_sim = await measure_cpu(engine, seconds)
            listening = asyncio.create_task(engine.play_wav(noise, realtime=True))
            await asyncio.sleep(1.0)  # the recognizer is loaded and decoding
            listen_console, listen_sim = await measure_cpu(engine, seconds)

            assert engine.set_speed(25)
            app.measuring = True
            repaints0, t0 = app.repaints, time.monotonic()
            probe = await start_deadline_probe()
            planned, held = await stream_phase(engine, seconds)
            floor = await stop_deadline_probe(probe)
            rate = (app.repaints - repaints0) / (time.monotonic() - t0)
            app.measuring = False
            listening.cancel()
            engine.emergency_stop("benchmark")

        frames = app.frame_ms
        print(f"UI frame time while moving and listening ({len(frames)} repaints, {rate:.1f} per second):")
        print(f"  repaint -> rendered   p50 {percentile(frames, 0.5):6.2f} ms  p95 {percentile(frames, 0.95):6.2f} ms"
              f"  max {max(frames):6.2f} ms")
        print("setpoint stream at 50 Hz with the TUI repainting, deviation of each interval from 20 ms:")
        report_planned("planned motions", planned)
        report_planned("held jog key", held)
        print(f"  host floor: a bare process on 20 ms deadlines beside it ({floor['scheduling']})"
              f"  jitter p50 {floor['p50']:5.2f} ms  p99 {floor['p99']:5.2f} ms  max {floor['max']:5.2f} ms")
        print("CPU with the TUI up, % of one core (console process, all threads | armsim):")
        print(f"  idle, link heartbeats only          {idle_console:5.1f} %  | {idle_sim:5.1f} %")
        print(f"  idle-listening, live-paced WAV      {listen_console:5.1f} %  | {listen_sim:5.1f} %")
        jitter = planned.jitter_ms() + held.jitter_ms()
        p95, p99 = percentile(frames, 0.95), percentile(jitter, 0.99)
        worst = max(jitter) if jitter else float("nan")
        print(f"planned motions only: jitter p99 {percentile(planned.jitter_ms(), 0.99):.2f} ms; "
              f"held jog only: p99 {percentile(held.jitter_ms(), 0.99):.2f} ms")
        period_ms = 1000.0 / app.refresh_hz
        print(f"goals: UI frame p95 {p95:.1f} ms (<= {period_ms:.0f} ms: {'met' if p95 <= period_ms else 'NOT met'}), "
              f"jitter p99 {p99:.2f} ms (<= 2 ms: {'met' if p99 <= 2 else 'NOT met'}), "
              f"max {worst:.2f} ms (<= 5 ms: {'met' if worst <= 5 else 'NOT met'}), "
              f"idle-listening CPU {listen_console:.1f} % (<= 15 %: {'met' if listen_console <= 15 else 'NOT met'})")
        if floor["p99"] > 2:
            print(f"note: the host's own floor (p99 {floor['p99']:.2f} ms) is above the jitter goal: no design inside"
                  " the console can meet it on this machine now")
        if os.getloadavg()[0] > (os.cpu_count() or 1):
            print("note: the machine is loaded (more runnable tasks than cores); rerun on a quiet machine")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each measurement")
    parser.add_argument("--size", default="120x40", help="terminal size WIDTHxHEIGHT")
    parser.add_argument("--refresh-hz", type=float, default=25.0, help="panel repaint rate (the app's default: 25)")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    asyncio.run(main(args.seconds, (width, height), args.refresh_hz))
