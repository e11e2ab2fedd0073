"""Enrollment by microphone in the terminal (`armconsole train NAME`), through the real microphone code path:
a private PulseAudio null sink is the microphone (tests/fixtures/engine.py's ``PulseMicrophone``), the test
speaks each prompt it is shown into it (flite), and the real checks and the real build run.

Test-sized: five prompts (the fewest a profile is built from). The flow's lines on a pipe are plain, one per
step, so the test follows them as a person follows the screen.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from console.voice import profiles
from console.voice.recognizers import sphinx_adaptation
from tests.helpers import REPO, require_tool

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

COUNT = 5
VOICE = "flite:slt"
TIMEOUT = "6"  # a take's wait for speech: paplay can take seconds to start on a loaded machine
PROMPT_LINE = re.compile(r"^(p\d+)  (\d+) of (\d+)  say: (.+)$")


class Flow:
    """`armconsole train NAME` in a subprocess; its stdout lines, read by a thread."""

    def __init__(self, env: dict[str, str], *args: str) -> None:
        self.process = subprocess.Popen([sys.executable, "-u", "-m", "console", "train", *args], env=env, cwd=REPO,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                        text=True)
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def next_line(self, want, timeout: float = 60.0) -> str:
        """The next line for which ``want(line)`` holds (lines in between are kept in ``lines``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if want(line):
                return line
        raise AssertionError(f"no such line within {timeout} s; got {self.lines[-8:]}; stderr: {self.stderr()}")

    def stderr(self) -> str:
        if self.process.poll() is None:
            return "(still running)"
        return self.process.stderr.read() if self.process.stderr else ""

    def finish(self, timeout: float = 180.0) -> int:
        code = self.process.wait(timeout)
        while (line := self._queue.get(timeout=10)) is not None:  # the reader thread's last lines
            self.lines.append(line)
        self.err = self.process.stderr.read() if self.process.stderr else ""
        return code

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.communicate()


@pytest.fixture
def env(pulse_microphone, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    for tool in ("sphinx_fe", "pocketsphinx_mdef_convert", str(sphinx_adaptation.SPHINXTRAIN_DIR / "bw")):
        require_tool(tool)
    data_home = tmp_path / "data"
    data_home.mkdir()
    monkeypatch.setenv("XDG_DATA_HOME", str(data_home))
    return dict(os.environ)


def say(flow: Flow, mic, clips) -> tuple[str, str]:
    """Speak the prompt the flow shows into the microphone until a take is accepted; (id, text)."""
    shown = PROMPT_LINE.match(flow.next_line(lambda line: PROMPT_LINE.match(line) is not None))
    assert shown is not None
    while True:
        flow.next_line(lambda line: line == "  listening")
        mic.play(clips.clip(shown.group(4), VOICE)).wait(60)
        verdict = flow.next_line(lambda line: line in ("  ok",) or line.startswith("  rejected:"))
        if verdict == "  ok":
            return shown.group(1), shown.group(4)
        assert "say it again" in verdict, verdict  # a garbled playback on a loaded machine: say it again
        flow.next_line(lambda line: PROMPT_LINE.match(line) is not None and line.startswith(shown.group(1)))


def test_training_by_microphone_rejects_silence_asks_again_and_resumes_after_ctrl_c(env, pulse_microphone, clips):
    mic = pulse_microphone
    first = Flow(env, "tester", "--count", str(COUNT), "--timeout", TIMEOUT)
    try:
        shown = first.next_line(lambda line: PROMPT_LINE.match(line) is not None)
        assert shown.startswith(f"p01  1 of {COUNT}  say: ")
        first.next_line(lambda line: line == "  listening")  # say nothing: a silent take
        verdict = first.next_line(lambda line: line.startswith("  rejected:"))
        assert "no speech" in verdict and "say it again" in verdict
        asked_again = first.next_line(lambda line: PROMPT_LINE.match(line) is not None)
        assert asked_again == shown
        while True:
            first.next_line(lambda line: line == "  listening")
            mic.play(clips.clip(PROMPT_LINE.match(shown).group(4), VOICE)).wait(60)
            if first.next_line(lambda line: line == "  ok" or line.startswith("  rejected:")) == "  ok":
                break
            first.next_line(lambda line: PROMPT_LINE.match(line) is not None)
        assert say(first, mic, clips)[0] == "p02"
        first.next_line(lambda line: PROMPT_LINE.match(line) is not None and line.startswith("p03"))
        first.process.send_signal(signal.SIGINT)  # Ctrl-C while p03 is being asked
        assert first.finish(30) == 130, (first.lines[-5:], first.err)
    finally:
        first.kill()
    stopped = first.lines[-1]
    assert stopped.startswith(f"stopped: 2 of {COUNT} takes kept in ") and "continuing at p03" in stopped, first.lines
    pending = Path(env["XDG_DATA_HOME"]) / "armconsole" / "voices" / ".pending" / "tester"
    assert sorted(p.name for p in pending.glob("*.wav")) == ["p01.wav", "p02.wav"]
    assert profiles.list_profiles() == []  # pending takes are no profile

    second = Flow(env, "tester", "--timeout", TIMEOUT)
    try:
        resumed = second.next_line(lambda line: line.startswith("continuing"))
        assert f"2 of {COUNT} takes kept" in resumed
        ids = [say(second, mic, clips)[0] for _ in range(COUNT - 2)]
        assert ids == ["p03", "p04", "p05"]
        assert second.finish() == 0, second.err
    finally:
        second.kill()
    built = [line for line in second.lines if line.startswith("voice profile 'tester'")]
    assert built and f"{COUNT} recording(s) used" in built[0], second.lines
    assert not pending.exists()
    resolved = profiles.resolve("tester", sphinx_adaptation.model_identity())
    assert [p["id"] for p in resolved.metadata["prompts"]] == [f"p0{i}" for i in range(1, COUNT + 1)]


def test_no_microphone_is_one_clear_line(tmp_path: Path):
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-m", "console", "train", "tester", "--count", "5", "--device",
                          "no-such-microphone"], env=env, cwd=REPO, capture_output=True, text=True, timeout=120,
                         stdin=subprocess.DEVNULL)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("armconsole: error: microphone: "), out.stderr
    assert "no-such-microphone" in lines[0] or "PortAudio" in lines[0]


def test_a_pending_session_keeps_its_prompts_and_restart_discards_it(tmp_path: Path):
    import numpy as np

    from console.errors import UserError
    from console.voice import grammar as grammar_module
    from console.voice.enrollment_session import TrainingSession

    grammar = grammar_module.load_grammar()
    session = TrainingSession.open("tester", grammar, 5, root=tmp_path)
    session.keep(session.prompts[0], np.zeros(1600, dtype=np.int16))
    again = TrainingSession.open("tester", grammar, root=tmp_path)
    assert again.prompts == session.prompts and [p.id for p in again.remaining()] == ["p02", "p03", "p04", "p05"]
    with pytest.raises(UserError, match="pending.*--restart"):
        TrainingSession.open("tester", grammar, 30, root=tmp_path)
    fresh = TrainingSession.open("tester", grammar, 30, root=tmp_path, restart=True)
    assert len(fresh.remaining()) == 30 and not fresh.started
    assert profiles.list_profiles(tmp_path) == []  # a pending session is never listed as a profile
