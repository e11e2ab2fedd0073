"""``armconsole listen`` and ``armconsole models`` as a user runs them: real processes, real audio."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.fixtures.audio import read_clip

pytestmark = pytest.mark.slow


def armconsole(*args: str, stdin: bytes | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console", *args], input=stdin, capture_output=True,
                          timeout=120, env={**os.environ, **(env or {})})


def test_listen_json_reports_each_file_with_intents_and_times(clips, tmp_path):
    a = clips.clip("open the gripper", "flite:slt")
    b = clips.clip("what is the weather like today", "flite:rms")
    out = armconsole("listen", str(a), str(b), "--json")
    assert out.returncode == 0, out.stderr.decode()
    lines = [json.loads(line) for line in out.stdout.decode().splitlines()]
    assert {line["file"] for line in lines} == {str(a), str(b)}
    first = [x for x in lines if x["file"] == str(a)]
    assert {"partial", "final", "intent"} <= {x["type"] for x in first}
    intent = next(x for x in first if x["type"] == "intent")
    assert intent["name"] == "gripper" and intent["slots"] == {"action": "open"}
    assert 0 < intent["confidence"] <= 1 and intent["audio_time"] > 0.5
    second = [x for x in lines if x["file"] == str(b)]
    assert not [x for x in second if x["type"] == "intent"]
    assert any(x["type"] == "rejected" and x["reason"] for x in second)
    times = [x["audio_time"] for x in first]
    assert times == sorted(times)


def test_listen_reads_raw_pcm_from_stdin(clips):
    pcm = read_clip(clips.clip("close the gripper", "flite:slt")).tobytes()
    out = armconsole("listen", "-", "--json", stdin=pcm)
    assert out.returncode == 0, out.stderr.decode()
    intents = [json.loads(x) for x in out.stdout.decode().splitlines() if '"intent"' in x]
    assert intents and intents[-1]["slots"] == {"action": "close"} and intents[-1]["file"] == "-"


def test_listen_human_output_and_a_bad_file(clips, tmp_path):
    out = armconsole("listen", str(clips.clip("slow down", "flite:slt")))
    assert out.returncode == 0
    assert "-> speed change=slower" in out.stdout.decode()
    bad = tmp_path / "x.wav"
    bad.write_bytes(b"not audio")
    out = armconsole("listen", str(bad))
    assert out.returncode == 1
    assert "not a PCM WAV file" in out.stderr.decode() and "Traceback" not in out.stderr.decode()


def test_listen_stops_on_a_stop_word_the_users_grammar_file_adds(clips, tmp_path):
    """`armconsole listen` as a user runs it, with `[voice] grammar_files` naming a file that adds "cease" as a
    stop word: the stop is reported from a partial, before the final (issue 10: it used to wait for the final)."""
    mine = tmp_path / "mine.toml"
    mine.write_text('[stop_words]\nstop = ["cease"]\n\n[[intents.stop]]\nsentences = ["cease [now]"]\n')
    config = tmp_path / "config.toml"
    config.write_text(f"[voice]\ngrammar_files = [{json.dumps(str(mine))}]\n")
    out = armconsole("--config", str(config), "listen", str(clips.clip("cease", "flite:slt")), "--json")
    assert out.returncode == 0, out.stderr.decode()
    lines = [json.loads(line) for line in out.stdout.decode().splitlines()]
    kinds = [(x["type"], x.get("name"), x.get("from_partial")) for x in lines if x["type"] != "partial"]
    assert kinds == [("intent", "stop", True), ("final", None, None)], lines


def test_listen_with_vosk_and_no_model_says_what_to_do(clips, tmp_path):
    env = {"VOSK_MODEL_PATH": "", "XDG_CONFIG_HOME": str(tmp_path)}
    out = armconsole("listen", str(clips.clip("stop", "flite:slt")), "--backend", "vosk", env=env)
    assert out.returncode == 1
    err = out.stderr.decode()
    assert "models --download" in err and "--model" in err and "Traceback" not in err


def test_models_lists_recognizers_and_says_what_to_do(tmp_path):
    out = armconsole("models", "--json", env={"XDG_CONFIG_HOME": str(tmp_path), "VOSK_MODEL_PATH": ""})
    assert out.returncode == 0, out.stderr.decode()
    info = json.loads(out.stdout)
    assert info["recognizers"]["pocketsphinx"]["available"]
    assert info["advice"]
    human = armconsole("models", env={"XDG_CONFIG_HOME": str(tmp_path)}).stdout.decode()
    assert "pocketsphinx" in human and "next:" in human


def test_models_download_offline_fails_with_a_clear_message(tmp_path):
    if os.environ.get("ARMCONSOLE_ONLINE"):
        pytest.skip("this machine is online")
    out = armconsole("models", "--download", "--dir", str(tmp_path / "models"),
                     env={"XDG_CONFIG_HOME": str(tmp_path)})
    assert out.returncode == 1
    err = out.stderr.decode()
    assert "cannot download" in err and "--model" in err and "Traceback" not in err
    assert not (tmp_path / "models").exists()


def _verdicts(lines, name):
    return [(x["type"], x.get("text"), x.get("name"), x.get("slots"), x.get("reason"))
            for x in lines if x["file"] == name and x["type"] in ("final", "intent", "rejected")]


def test_listen_gives_each_file_the_verdict_it_gets_alone(clips):
    """Acceptance F3: one model for many files must not make a file's verdict depend on the files before it."""
    files = [str(clips.clean(text, "espeak:en-us")) for text in
             ("turn the base left thirty degrees", "go to pose one", "the weather is lovely in spring")]
    together = armconsole("listen", *files, "--json")
    assert together.returncode == 0, together.stderr.decode()
    batch = [json.loads(line) for line in together.stdout.decode().splitlines()]
    for name in files:
        alone = armconsole("listen", name, "--json")
        assert alone.returncode == 0, alone.stderr.decode()
        single = [json.loads(line) for line in alone.stdout.decode().splitlines()]
        assert _verdicts(batch, name) == _verdicts(single, name) != []
    assert not [x for x in batch if x["file"] == files[-1] and x["type"] == "intent"]
