"""Engine benchmark: setpoint-stream jitter at 50 Hz and CPU use while idle-listening.

Runs the real engine on the real simulated arm (firmware/build/armsim on a pty, paced at the configured
115200 baud) and prints, from one run:

* setpoint stream jitter (p50 / p99 / max), for a planned motion and for a held jog key, with the recognizer
  decoding live-paced audio at the same time (the worst realistic case). Both go through the link's one
  streamer thread, which records each frame's write time (``ArmLink.recent_streams``): the jitter is the
  deviation of each interval between two writes from its scheduled interval;
* the link's own asked -> written latency of setpoints (p50 / p99), i.e. how late they reach the wire;
* CPU use of the console process (all its threads) and of armsim, in % of one core: idle (link
  heartbeats only), and idle-listening (the recognizer fed live-paced room noise, as from a microphone).

    python benchmarks/engine_benchmark.py [--seconds 8]

Goals: jitter p99 <= 2 ms and max <= 5 ms for plans and held jog (issue 10; 3 ms in issue 7),
idle-listening CPU <= 15 % of one core. The TUI benchmark adds the UI
frame time on top of the same figures.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.stats import percentile  # noqa: E402
from console.config import Config  # noqa: E402
from console.engine import Engine  # noqa: E402
from console.events import Event  # noqa: E402
from console.voice.audio import write_wav  # noqa: E402

FRAME_MS = 20.0
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def process_cpu_s(pid: int) -> float:
    """utime + stime of a process (all threads), in seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def room_noise_wav(path: Path, seconds: float, level_dbfs: float = -50.0, seed: int = 1) -> Path:
    """Pink-ish noise at a quiet room level: what an idle microphone delivers."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 16000)
    spectrum = np.fft.rfft(rng.normal(size=n))
    f = np.arange(spectrum.size)
    f[0] = 1
    noise = np.fft.irfft(spectrum / np.sqrt(f), n)
    noise = noise / (np.sqrt(np.mean(noise**2)) + 1e-12) * 32768 * 10 ** (level_dbfs / 20)
    return write_wav(path, noise)


@contextlib.contextmanager
def pulse_microphone(folder: Path, noise: Path):
    """A real microphone path without a sound card: a private PulseAudio daemon with a null sink that
    plays room noise, captured through its monitor by sounddevice's InputStream (ALSA's pulse plugin).

    Yields True when it runs, False when pulseaudio/paplay are missing (then live-paced WAV input is used).
    """
    if not (shutil.which("pulseaudio") and shutil.which("paplay")):
        yield False
        return
    runtime = folder / "pulse"
    (runtime / "alsa").mkdir(parents=True)
    socket = runtime / "native"
    env = dict(os.environ, HOME=str(runtime), XDG_RUNTIME_DIR=str(runtime), PULSE_SERVER=f"unix:{socket}")
    daemon = subprocess.Popen(
        ["pulseaudio", "-n", "--daemonize=no", "--exit-idle-time=-1", "--use-pid-file=no",
         "--load=module-null-sink sink_name=bench",
         f"--load=module-native-protocol-unix socket={socket} auth-anonymous=1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    player = None
    saved = {k: os.environ.get(k) for k in ("PULSE_SERVER", "XDG_CONFIG_HOME")}
    try:
        for _ in range(100):
            if socket.exists():
                break
            time.sleep(0.05)
        player = subprocess.Popen(["paplay", "--device=bench", str(noise)], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        (runtime / "alsa" / "asoundrc").write_text(
            'pcm.!default { type pulse; device "bench.monitor" }\nctl.!default { type pulse }\n')
        os.environ["PULSE_SERVER"] = env["PULSE_SERVER"]
        os.environ["XDG_CONFIG_HOME"] = str(runtime)
        yield True
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        for proc in (player, daemon):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(3)
                if proc.poll() is None:
                    proc.kill()


#: id(stream handle) -> [(when the streamer handed frame i to the link, frame i's deadline)], once
#: ``log_handovers()`` has wrapped ``ArmLink._stream_send``: tells a late streamer from a late writer.
HANDOVERS: dict[int, list[tuple[float, float]]] = {}


def log_handovers() -> None:
    """Record when each streamed frame reaches ``ArmLink._stream_send`` (before the engine starts)."""
    from console.link.serial_link import ArmLink

    original = ArmLink._stream_send

    def logged(self, handle, pulses, move_ms, at):
        HANDOVERS.setdefault(id(handle), []).append((time.monotonic(), at))
        return original(self, handle, pulses, move_ms, at)

    ArmLink._stream_send = logged


class WireClock:
    """Write times of the frames the link's streamer thread sent, one segment per stream (per plan pass).

    Each interval is compared with its scheduled one (the plan's sample times), so a short last sample of a
    step is not counted as jitter; ``lateness_ms`` is each frame's write time minus its deadline.
    """

    def __init__(self, link) -> None:
        self.link = link
        self._known = {id(h) for h in link.recent_streams}
        self.handles: list = []

    def collect(self) -> None:
        for handle in list(self.link.recent_streams):
            if id(handle) not in self._known:
                self._known.add(id(handle))
                self.handles.append(handle)

    @property
    def frames(self) -> int:
        return sum(h.frames_sent for h in self.handles)

    def jitter_ms(self) -> list[float]:
        out: list[float] = []
        for h in self.handles:
            sent = np.array(h.send_times)
            planned = np.asarray(h.dues[:len(sent)])
            out.extend(np.abs(np.diff(sent) - np.diff(planned)) * 1000.0)
        return out

    def lateness_ms(self) -> list[float]:
        return [(s - d) * 1000.0 for h in self.handles for s, d in zip(h.send_times, h.deadlines)]

    def late_causes(self, threshold_ms: float = 1.0) -> tuple[int, int] | None:
        """(frames written more than ``threshold_ms`` late, how many of them the streamer handed over only
        after their deadline); None without ``log_handovers``."""
        if not HANDOVERS:
            return None
        late = streamer_late = 0
        for h in self.handles:
            handed = HANDOVERS.get(id(h), [])
            for i, (sent, deadline) in enumerate(zip(h.send_times, h.deadlines)):
                if (sent - deadline) * 1000.0 > threshold_ms:
                    late += 1
                    if i < len(handed) and handed[i][0] >= handed[i][1]:
                        streamer_late += 1
        return late, streamer_late


def console_pids(engine: Engine) -> list[int]:
    """The console: this process and, once voice is up, its recognizer process."""
    voice = engine.voice
    pid = voice.recognizer_pid if voice is not None else None
    return [os.getpid()] + ([pid] if pid else [])


async def measure_cpu(engine: Engine, seconds: float) -> tuple[float, float]:
    pids, sim = console_pids(engine), engine.sim_arm.pid
    c0, s0, t0 = sum(map(process_cpu_s, pids)), process_cpu_s(sim), time.monotonic()
    await asyncio.sleep(seconds)
    c1, s1, t1 = sum(map(process_cpu_s, pids)), process_cpu_s(sim), time.monotonic()
    wall = t1 - t0
    return 100.0 * (c1 - c0) / wall, 100.0 * (s1 - s0) / wall


def report_jitter(name: str, clock) -> None:
    j = clock.jitter_ms()
    print(f"  {name:<34} frames {clock.frames:5d}  jitter p50 {percentile(j, 0.5):5.2f} ms  "
          f"p99 {percentile(j, 0.99):5.2f} ms  max {max(j) if j else float('nan'):5.2f} ms")


async def bare_timer_jitter(seconds: float) -> list[float]:
    """The machine's own floor: a bare asyncio loop waking every 20 ms on absolute deadlines, no engine."""
    loop = asyncio.get_running_loop()
    times = []
    deadline = loop.time()
    while len(times) < seconds * 50:
        deadline += FRAME_MS / 1000
        await asyncio.sleep(max(0.0, deadline - loop.time()))
        times.append(time.monotonic())
    return [abs(v - FRAME_MS) for v in np.diff(np.array(times)) * 1000.0]


def spoken_clip(folder: Path, text: str) -> Path | None:
    """A 16 kHz clip of ``text`` from espeak-ng (padded with room-level silence), or None without it."""
    if not (shutil.which("espeak-ng") and shutil.which("sox")):
        return None
    name = "".join(c for c in text if c.isalnum())[:24]
    raw, out = folder / f"{name}-raw.wav", folder / f"{name}.wav"
    subprocess.run(["espeak-ng", "-v", "en-us", "-w", str(raw), text], check=True, capture_output=True)
    subprocess.run(["sox", str(raw), "-r", "16000", "-c", "1", "-b", "16", str(out), "pad", "0.5", "0.8"],
                   check=True, capture_output=True)
    return out


async def estop_latency(engine: Engine, clip: Path, runs: int = 3) -> list[tuple[float, int]]:
    """Say "emergency stop" (live-paced) during a long jog: (hand-over latency ms, frames after the stop)."""
    out = []
    for _ in range(runs):
        events: list[Event] = []
        unsubscribe = engine.subscribe(events.append)
        sign = 1.0 if engine.state.joints[0] < 0 else -1.0
        motion = engine.jog("base", sign * 60.0)
        await asyncio.sleep(0.2)
        await engine.play_wav(clip, realtime=True)
        await motion
        unsubscribe()
        stops = [e for e in events if e.type == "estop"]
        if stops:
            late = sum(1 for e in events if e.type == "frame" and e.t > stops[0].t)
            out.append((float(stops[0].data.get("latency_ms", float("nan"))), late))
        engine.resume("benchmark")
    return out


async def planned_phase(engine: Engine, seconds: float) -> WireClock:
    """Planned back-and-forth turns for ``seconds``, timed at the wire (the streamer's write times)."""
    wire = WireClock(engine.link)
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        for text in ("turn left 40 degrees", "turn right 40 degrees"):
            if not await engine.execute(text, "script"):
                raise SystemExit(f"benchmark motion {text!r} was refused: {engine.state.last_rejection}")
    wire.collect()
    return wire


async def stream_phase(engine: Engine, seconds: float) -> tuple[WireClock, WireClock]:
    """Planned back-and-forth turns for ``seconds``, then held jog keys for half as long; both at the wire."""
    planned = await planned_phase(engine, seconds)
    held = WireClock(engine.link)
    t0 = time.monotonic()
    sign = 1.0
    while time.monotonic() - t0 < seconds / 2:
        presses = []
        # A key held for 0.8 s, autorepeat every 40 ms, 3 degrees a press: faster than the wrist may turn at
        # this speed, so the tracker streams without pause (stopping on the target ends a motion).
        for _ in range(20):
            presses.append(engine.jog("wrist", sign * 3.0))
            await asyncio.sleep(0.04)
        await asyncio.gather(*presses)
        sign = -sign
    held.collect()
    return planned, held


def report_planned(label: str, clock: WireClock) -> None:
    report_jitter(f"{label} (at the wire)", clock)
    causes = clock.late_causes()
    if causes is not None:
        print(f"  {'':<34} written > 1 ms late: {causes[0]} frames, {causes[1]} of them handed over after "
              f"their deadline (the streamer woke late), the rest late in the writer")
    if clock.handles:
        late = clock.lateness_ms()
        print(f"  {'':<34} lateness after deadline p50 {percentile(late, 0.5):5.2f} ms  "
              f"p99 {percentile(late, 0.99):5.2f} ms  max {max(late):5.2f} ms")


async def main(seconds: float) -> None:
    config = Config()
    config.voice.listen = "off"
    with tempfile.TemporaryDirectory() as tmp:
        config.poses.file = str(Path(tmp) / "poses.toml")
        noise = room_noise_wav(Path(tmp) / "room.wav", seconds * 3 + 10)
        engine = Engine(config, listen="off", interactive=False)
        await engine.start()
        try:
            assert engine.state.link.up, "the simulated arm did not come up (make -C firmware virtual)"
            print(f"engine + simulated arm ({engine.state.link.port}, {engine.state.link.baud} baud), "
                  f"Python {sys.version.split()[0]}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")

            floor = await bare_timer_jitter(min(seconds, 4.0))
            print(f"  machine floor: bare asyncio 20 ms timer, no engine: jitter p50 {percentile(floor, 0.5):5.2f} ms  "
                  f"p99 {percentile(floor, 0.99):5.2f} ms  max {max(floor):5.2f} ms")

            # Idle: nothing but the link's heartbeats and status polls.
            idle_console, idle_sim = await measure_cpu(engine, seconds)

            # Idle-listening through the real microphone path (PulseAudio null sink -> sounddevice), when
            # the machine has PulseAudio; and through live-paced WAV input, which needs nothing.
            mic_console = mic_sim = None
            with pulse_microphone(Path(tmp), noise) as have_pulse:
                if have_pulse:
                    await engine.set_listening("on")
                    await asyncio.sleep(1.5)  # recognizer loaded, stream running
                    if engine.state.voice_available and engine.state.listening == "on":
                        mic_console, mic_sim = await measure_cpu(engine, seconds)
                    await engine.set_listening("off")
            listening = asyncio.create_task(engine.play_wav(noise, realtime=True))
            await asyncio.sleep(1.0)  # recognizer running
            listen_console, listen_sim = await measure_cpu(engine, seconds)

            # Setpoint streams while someone talks (out-of-grammar speech, live-paced: the recognizer
            # decodes and finishes utterances), then again with voice quiet.
            listening.cancel()
            chatter = spoken_clip(Path(tmp), "the weather is lovely in the mountains today, isn't it") or noise

            async def talk() -> None:
                while True:
                    await engine.play_wav(chatter, realtime=True, wait=False)

            talking = asyncio.create_task(talk())
            assert engine.set_speed(25)
            busy = await stream_phase(engine, seconds)
            talking.cancel()
            await asyncio.sleep(0.5)
            quiet = await stream_phase(engine, seconds)
            engine.emergency_stop("benchmark")
            engine.resume("benchmark")
            clip = spoken_clip(Path(tmp), "emergency stop")
            stops = await estop_latency(engine, clip) if clip is not None else []

            print("setpoint stream at 50 Hz, deviation of each interval from 20 ms:")
            for label, (planned, held) in (("someone talking (recognizer decoding speech)", busy), ("quiet", quiet)):
                print(f" {label}:")
                report_planned("planned motions", planned)
                report_planned("held jog key", held)
            latency = list(engine.link.setpoint_latency_ms)
            if latency:
                print(f"  link asked -> written latency (last {len(latency)}): p50 {percentile(latency, 0.5):5.2f} ms  "
                      f"p99 {percentile(latency, 0.99):5.2f} ms")
            if stops:
                latencies = ", ".join(f"{ms:.2f}" for ms, _ in stops)
                frames = ", ".join(str(n) for _, n in stops)
                print(f"e-stop spoken during a move ({len(stops)} runs, espeak-ng): stop word in a partial -> "
                      f"executor.stop() + link.stop() in {latencies} ms; setpoints after it: {frames}")
            else:
                print("e-stop latency: skipped (no espeak-ng/sox, or the stop word was not heard)")
            print("CPU, % of one core (console: engine process + recognizer process, all threads | armsim):")
            print(f"  idle, link heartbeats only                           {idle_console:5.1f} %  | {idle_sim:5.1f} %")
            if mic_console is not None:
                print(f"  idle-listening, microphone (PulseAudio -> sounddevice) {mic_console:5.1f} %  | {mic_sim:5.1f} %")
            else:
                print("  idle-listening, microphone: skipped (no pulseaudio/paplay here)")
            print(f"  idle-listening, live-paced WAV room noise            {listen_console:5.1f} %  | {listen_sim:5.1f} %")
            worst = max(listen_console, mic_console or 0.0)
            jitter = [j for clock in (*busy, *quiet) for j in clock.jitter_ms()]
            p99 = percentile(jitter, 0.99)
            planned_p99 = percentile(busy[0].jitter_ms() + quiet[0].jitter_ms(), 0.99)
            worst_jitter = max(jitter) if jitter else float("nan")
            print(f"goals: jitter p99 {p99:.2f} ms, planned motions only {planned_p99:.2f} ms "
                  f"(<= 2 ms: {'met' if p99 <= 2 else 'NOT met'}), max {worst_jitter:.2f} ms "
                  f"(<= 5 ms: {'met' if worst_jitter <= 5 else 'NOT met'}), "
                  f"idle-listening CPU {worst:.1f} % (<= 15 %: {'met' if worst <= 15 else 'NOT met'})")
            if statistics.mean(jitter) > 5:
                print("note: the machine is loaded (2 cores shared); rerun on a quiet machine for clean figures")
        finally:
            await engine.shutdown()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each measurement")
    args = parser.parse_args()
    asyncio.run(main(args.seconds))
