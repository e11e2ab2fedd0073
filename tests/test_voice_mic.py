"""The microphone path through sounddevice's real InputStream, fed by a virtual device.

These machines have no sound card, so each test module starts its own PulseAudio daemon (private runtime
dir and socket, a null sink, anonymous auth), plays a spoken command into the sink with ``paplay`` and
captures the sink's monitor through ALSA's ``pulse`` device: PortAudio, the callback, the bounded queue,
resampling and the recognizer all run for real. The daemon is stopped after the module. The capturing side
runs in a subprocess so that PortAudio sees the daemon's environment from its first initialization.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from console.voice.recognizers.audio_gaps import GAP_REASON
from tests.helpers import REPO, missing, require_tool, wait_until

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pulse(tmp_path_factory):
    """A private PulseAudio daemon with a null sink; yields the environment clients need."""
    require_tool("pulseaudio")
    require_tool("paplay")
    if not Path("/usr/lib/x86_64-linux-gnu/alsa-lib/libasound_module_pcm_pulse.so").exists() and \
            not list(Path("/usr/lib").glob("*/alsa-lib/libasound_module_pcm_pulse.so")):
        missing("the ALSA pulse plugin (Debian: libasound2-plugins)")
    home = tmp_path_factory.mktemp("pulse")
    runtime = home / "run"
    runtime.mkdir(mode=0o700)
    socket = runtime / "native"
    env = {**os.environ, "HOME": str(home), "XDG_RUNTIME_DIR": str(runtime), "XDG_CONFIG_HOME": str(home),
           "PULSE_SERVER": f"unix:{socket}"}
    subprocess.run(
        ["pulseaudio", "-D", "-n", "--exit-idle-time=-1", "--system=false", "--disallow-exit",
         "--use-pid-file=yes", "--log-target=stderr",
         "--load=module-null-sink sink_name=virtual_mic rate=16000 channels=1",
         f"--load=module-native-protocol-unix socket={socket} auth-anonymous=1"],
        env=env, check=True, capture_output=True, timeout=20)
    pid_file = runtime / "pulse" / "pid"
    wait_until(lambda: socket.exists() and pid_file.exists(), 10, "PulseAudio started")
    pid = int(pid_file.read_text().split()[0])
    subprocess.run(["pactl", "set-default-source", "virtual_mic.monitor"], env=env, capture_output=True)
    yield env
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)


def start_listening(env, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "console", "listen", "--json", "--device", "pulse", *args],
                            env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def read_until(process: subprocess.Popen, want, timeout: float = 20.0) -> list[dict]:
    """Lines from the listener until ``want(line)`` holds (or the timeout); a thread does the reading."""
    import queue
    import threading

    lines: queue.Queue = queue.Queue()
    if not hasattr(process, "_line_reader"):
        def pump() -> None:
            for raw in process.stdout:
                lines.put(raw)
            lines.put(None)

        process._line_reader = (threading.Thread(target=pump, daemon=True), lines)
        process._line_reader[0].start()
    lines = process._line_reader[1]
    got: list[dict] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            raw = lines.get(timeout=0.2)
        except queue.Empty:
            continue
        if raw is None:
            break
        got.append(json.loads(raw))
        if want(got[-1]):
            break
    return got


def stop(process: subprocess.Popen) -> str:
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return err


def wait_until_capturing(env, timeout: float = 15.0) -> None:
    """The listener has opened the stream when PulseAudio shows a recording client."""
    def recording() -> bool:
        out = subprocess.run(["pactl", "list", "short", "source-outputs"], env=env, capture_output=True, text=True)
        return bool(out.stdout.strip())

    wait_until(recording, timeout, "the listener opened the microphone", interval=0.1)


def test_a_spoken_command_into_the_virtual_microphone_comes_out_as_its_intent(pulse, clips):
    listener = start_listening(pulse)
    lines: list[dict] = []
    try:
        wait_until_capturing(pulse)
        # Like a user, say it again when the console says it lost audio (a capture that fell behind on a
        # loaded machine: tests/test_voice_audio_gaps.py); any other refusal or intent ends the test.
        for _attempt in range(3):
            subprocess.run(["paplay", str(clips.clip("move the elbow up ten degrees", "flite:slt"))], env=pulse,
                           check=True, timeout=20)
            lines += read_until(listener, lambda x: x["type"] in ("intent", "rejected"))
            if not (lines and lines[-1]["type"] == "rejected" and GAP_REASON in lines[-1]["reason"]):
                break
    finally:
        err = stop(listener)
    intents = [x for x in lines if x["type"] == "intent"]
    assert intents, (lines, err)
    assert intents[0]["file"] == "mic"
    assert intents[0]["name"] == "jog"
    assert intents[0]["slots"] == {"joint": "elbow", "direction": "up", "degrees": 10}
    assert any(x["type"] == "partial" for x in lines)


def test_stop_from_the_microphone_acts_from_a_partial(pulse, clips):
    listener = start_listening(pulse)
    try:
        wait_until_capturing(pulse)
        subprocess.run(["paplay", str(clips.clip("stop", "flite:rms"))], env=pulse, check=True, timeout=20)
        lines = read_until(listener, lambda x: x["type"] == "final")
    finally:
        stop(listener)
    stops = [x for x in lines if x["type"] == "intent" and x["name"] == "stop"]
    assert stops and stops[0]["from_partial"]


CAPTURE = textwrap.dedent("""
    import asyncio, sys
    from console.voice.audio import MicrophoneSource, AudioUnavailable
    async def main():
        source = MicrophoneSource("pulse", rate={rate})
        n = 0
        try:
            async for block in source:
                n += 1
                if n == 1:
                    print("open", source.rate, flush=True)
                if n % 10 == 0:
                    print("blocks", n, block.samples.size, round(block.level_dbfs, 1), flush=True)
        except AudioUnavailable as err:
            print("unavailable", err, flush=True)
    asyncio.run(main())
""")


def test_a_48k_device_is_resampled_to_16k_blocks(pulse):
    proc = subprocess.Popen([sys.executable, "-c", CAPTURE.format(rate=48000)], env=pulse, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().split()
        blocks = proc.stdout.readline().split()
    finally:
        proc.kill()
        proc.communicate()
    assert first == ["open", "48000"]
    assert blocks[0] == "blocks" and abs(int(blocks[2]) - 480) <= 2  # 30 ms at 16 kHz


def test_a_device_that_goes_away_mid_stream_is_a_clear_error(pulse, tmp_path_factory):
    """Kill a second daemon under the capturing process: it must end with AudioUnavailable, not hang."""
    home = tmp_path_factory.mktemp("pulse-doomed")
    runtime = home / "run"
    runtime.mkdir(mode=0o700)
    socket = runtime / "native"
    env = {**pulse, "HOME": str(home), "XDG_RUNTIME_DIR": str(runtime), "PULSE_SERVER": f"unix:{socket}"}
    subprocess.run(["pulseaudio", "-D", "-n", "--exit-idle-time=-1", "--system=false", "--use-pid-file=yes",
                    "--load=module-null-sink sink_name=doomed",
                    f"--load=module-native-protocol-unix socket={socket} auth-anonymous=1"],
                   env=env, check=True, capture_output=True, timeout=20)
    pid_file = runtime / "pulse" / "pid"
    wait_until(lambda: pid_file.exists() and socket.exists(), 10, "the doomed PulseAudio started")
    pid = int(pid_file.read_text().split()[0])
    proc = subprocess.Popen([sys.executable, "-c", CAPTURE.format(rate=None)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("open")
        os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    last = out.strip().splitlines()[-1]
    assert last.startswith("unavailable") and "voice input is off" in last, out
