"""The session log's own rules (issue 15 section 2): rotation, a full disk, the [session] config, the audio.

Real parts: the recorder's writer thread on real files, the real CLI under a real file size limit
(RLIMIT_FSIZE, SIGXFSZ ignored as the console does itself), the real recognizer for the audio.
"""

from __future__ import annotations

import asyncio
import io
import json
import os
import resource
import signal
import subprocess
import sys
import wave
from pathlib import Path

import pytest

from console.config import ConfigError, parse_config
from console.events import Event
from console.session import store
from console.session.recorder import start_recorder
from tests.fixtures.engine import engine_config
from tests.helpers import REPO, wait_until_async

pytestmark = pytest.mark.timeout(180)

DEMO = REPO / "console" / "tui" / "demo"


def fake_log(folder: Path, stamp: str, size: int = 0, wavs: int = 0) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stamp}-1.jsonl"
    head = json.dumps({"type": "session", "format": 1, "t": 0, "started": stamp}) + "\n"
    path.write_text(head + "x" * size)
    for n in range(wavs):
        (folder / f"{path.stem}-u{n + 1:04d}.wav").write_bytes(b"RIFF")
    return path


@pytest.fixture
def state_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    return tmp_path / "state" / "armconsole" / "sessions"


async def test_a_new_session_keeps_the_newest_n_and_deletes_their_wavs(state_home: Path, tmp_path: Path) -> None:
    old = [fake_log(state_home, f"2020010{d}T000000Z", wavs=1) for d in range(1, 6)]
    config = engine_config(tmp_path)
    config.session.keep = 3
    reports: list[str] = []
    recorder = await start_recorder(config, port=None, sim=True, report=reports.append)
    assert recorder is not None
    recorder.close()
    left = sorted(p.name for p in state_home.glob("*.jsonl"))
    assert left == [old[3].name, old[4].name, recorder.path.name]
    assert sorted(p.name for p in state_home.glob("*.wav")) == [f"{old[3].stem}-u0001.wav",
                                                                 f"{old[4].stem}-u0001.wav"]
    assert reports == []


async def test_a_new_session_deletes_the_oldest_beyond_max_mb(state_home: Path, tmp_path: Path) -> None:
    old = [fake_log(state_home, f"2020010{d}T000000Z", size=400_000) for d in range(1, 5)]
    config = engine_config(tmp_path)
    config.session.max_mb = 1
    recorder = await start_recorder(config, port=None, sim=True, report=lambda message: None)
    assert recorder is not None
    recorder.close()
    assert sorted(p.name for p in state_home.glob("*.jsonl")) == [old[2].name, old[3].name, recorder.path.name]


async def test_a_session_that_outgrows_max_mb_stops_recording_with_one_error(state_home: Path, tmp_path: Path) -> None:
    config = engine_config(tmp_path)
    config.session.max_mb = 1
    reports: list[str] = []
    recorder = await start_recorder(config, port=None, sim=True, report=reports.append)
    assert recorder is not None
    for n in range(300):
        recorder(Event("reply", float(n), {"text": "y" * 10_000, "topic": "test"}))
    await wait_until_async(lambda: reports, 10, "the recorder to stop")
    recorder.close()
    assert len(reports) == 1 and "reached [session] max_mb (1 MB)" in reports[0]
    assert not recorder.active and recorder.path.stat().st_size <= 1024 * 1024


def test_a_full_disk_turns_recording_off_with_one_error_and_the_arm_keeps_moving(
        tmp_path: Path, armsim_binary: Path) -> None:
    """A file size limit (ulimit -f) as a full disk: the log write fails with EFBIG; the console goes on."""
    limit = 6000
    script = tmp_path / "script.txt"
    moves = ["open the gripper", "move up 20 millimeters", "turn the base left 20 degrees",
             "turn the base right 20 degrees", "move down 20 millimeters", "close the gripper", "go home"]
    script.write_text("\n".join(moves) + "\n")
    state = tmp_path / "state"

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    env = dict(os.environ, XDG_STATE_HOME=str(state), XDG_DATA_HOME=str(tmp_path / "data"))
    proc = subprocess.run([sys.executable, "-m", "console", "run", "--headless", "--sim", "--script", str(script)],
                          capture_output=True, text=True, timeout=120, cwd=REPO, env=env, preexec_fn=limited)
    events = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    assert proc.returncode == 0, (proc.stderr[-2000:], [e for e in events if e["type"] in ("error", "rejected")])
    errors = [e for e in events if e["type"] == "error"]
    assert len(errors) == 1 and "session recording stopped" in errors[0]["message"], errors
    assert "File too large" in errors[0]["message"]
    # The arm went on moving after the log stopped: frames after the error, every line done.
    assert [e for e in events if e["type"] == "frame" and e["t"] > errors[0]["t"]]
    assert [e["text"] for e in events if e["type"] == "done" and e["ok"]] == moves
    (log,) = (state / "armconsole" / "sessions").glob("*.jsonl")
    assert log.stat().st_size <= limit
    contents = store.load(log)  # what was written before the limit reads cleanly (a cut last line is skipped)
    assert contents.header["format"] == 1 and len(contents.skipped) <= 1


def test_record_false_writes_no_log(state_home: Path, tmp_path: Path, armsim_binary: Path) -> None:
    from console.headless import run_headless

    config = engine_config(tmp_path)
    config.session.record = False
    script = tmp_path / "s.txt"
    script.write_text("open the gripper\n")
    assert asyncio.run(run_headless(config, script=script, out=io.StringIO())) == 0
    assert not list(state_home.glob("*")) if state_home.exists() else True


@pytest.mark.parametrize(("text", "expected"), [
    ("[session]\nkeep = 0\n", "[session] keep: expected a value from 1 to 100000, got 0"),
    ("[session]\nrecord = \"yes\"\n", "[session] record: expected true or false, got a string (\"yes\")"),
    ("[session]\nmax_mb = -5\n", "[session] max_mb: expected a value from 1 to 1e+06, got -5"),
    ("[session]\nkeepp = 3\n", "unknown key 'keepp' in [session]; keys are record, keep, max_mb, record_audio"),
])
def test_bad_session_settings_are_config_errors(text: str, expected: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_config(text)
    assert expected in str(err.value)


def test_audio_without_a_log_is_refused_by_the_run_checks() -> None:
    text = "[session]\nrecord = false\nrecord_audio = true\n"
    parse_config(text)  # every command may read it
    with pytest.raises(ConfigError, match=r"\[session\] record_audio = true needs record = true"):
        parse_config(text, checks="run")


async def test_record_audio_keeps_each_utterance_as_a_wav_beside_the_log(
        state_home: Path, tmp_path: Path, armsim_binary: Path) -> None:
    from console.headless import run_headless

    clip = DEMO / "02-open-the-gripper.wav"
    config = engine_config(tmp_path)
    config.session.record_audio = True
    status = await run_headless(config, wav_files=(clip,), out=io.StringIO(), skip_types=frozenset({"frame"}))
    assert status == 0
    (log,) = state_home.glob("*.jsonl")
    finals = [e for e in store.load(log).events if e["type"] == "transcript" and e.get("kind") == "final"]
    assert finals and all("audio" in e for e in finals)
    wav_path = state_home / finals[0]["audio"]
    assert wav_path.name.startswith(log.stem) and wav_path.exists()
    with wave.open(str(wav_path)) as recorded, wave.open(str(clip)) as original:
        assert (recorded.getframerate(), recorded.getnchannels(), recorded.getsampwidth()) == (16000, 1, 2)
        assert 0.5 * original.getnframes() < recorded.getnframes() <= original.getnframes() * 1.05
    assert store.session_files(log)[1:] == sorted(state_home.glob("*.wav"))
