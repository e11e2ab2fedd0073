"""Enrollment end to end: synthetic takes of the prompts -> checks -> sphinxtrain adaptation -> a profile that
the real recognizer loads from disk; bad takes, missing files, damaged and foreign profiles, vosk.

The speaker is espeak-ng en-us (the voice the base model fits worst, so adaptation shows). The profile is
test-sized (8 prompts) and built once per module through the real command line.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from console.errors import UserError
from console.voice import enrollment, profiles, recognizers
from console.voice import grammar as grammar_module
from console.voice.audio import read_wav, write_wav
from tests.fixtures.audio import finals_of_file
from console.voice.enrollment_prompts import choose_prompts
from console.voice.enrollment_session import TrainingSession
from console.voice.noise_copies import DEFAULT_COPIES
from console.voice.recognizers import sphinx_adaptation
from tests.helpers import require_tool

pytestmark = pytest.mark.slow

VOICE = "espeak:en-us"
COUNT = 8
TEST_COMMANDS = ["open the gripper", "turn the base left thirty degrees", "go to pose three", "wave"]


def armconsole(*args: str, data_home: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console", *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "XDG_DATA_HOME": str(data_home)}, stdin=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def grammar():
    return grammar_module.load_grammar()


@pytest.fixture(scope="module")
def prompts(grammar):
    return choose_prompts(grammar, COUNT)


@pytest.fixture(scope="module")
def takes_dir(clips, prompts, tmp_path_factory):
    require_tool("espeak-ng")
    folder = tmp_path_factory.mktemp("takes")
    for prompt in prompts:
        shutil.copy(clips.clean(prompt.text, VOICE), folder / f"{prompt.id}.wav")
    return folder


@pytest.fixture(scope="module")
def built(takes_dir, tmp_path_factory):
    """The profile "tester", built by `armconsole train tester --from DIR --count 8 --json`."""
    for tool in ("sphinx_fe", "pocketsphinx_mdef_convert", str(sphinx_adaptation.SPHINXTRAIN_DIR / "bw")):
        require_tool(tool)
    data_home = tmp_path_factory.mktemp("data-home")
    out = armconsole("train", "tester", "--from", str(takes_dir), "--count", str(COUNT), "--json",
                     data_home=data_home)
    assert out.returncode == 0, out.stderr
    return data_home, json.loads(out.stdout)


@pytest.fixture
def data_home(built, monkeypatch):
    home, _ = built
    monkeypatch.setenv("XDG_DATA_HOME", str(home))
    return home


def decode_finals(recognizer, path):
    return [(r.text, r.rejected, r.details.get("grammar_score")) for r in finals_of_file(recognizer, path)]


def test_train_from_a_folder_writes_the_profile_with_its_metadata(built, prompts):
    home, report = built
    path = Path(report["path"])
    assert report["profile"] == "tester" and report["used"] == COUNT and report["rejected"] == []
    assert path == home / "armconsole" / "voices" / "tester" and 0 < report["seconds"] < 120
    meta = json.loads((path / "profile.json").read_text())
    assert meta["base_model"] == sphinx_adaptation.model_identity()
    assert [p["id"] for p in meta["prompts"]] == [p.id for p in prompts]
    assert set(meta["adaptation"]) == {"mllr_matrix", "map"} and meta["figures"]["frames"] > 1000
    assert sorted(f.name for f in (path / "recordings").iterdir()) == [f"{p.id}.wav" for p in prompts]
    assert (path / "mllr_matrix").stat().st_size > 0 and (path / "map" / "means").stat().st_size > 0
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no build left behind


def test_missing_silent_clipped_quiet_and_wrong_takes_are_rejected_with_reasons(clips, grammar, prompts, tmp_path):
    folder = tmp_path / "bad"
    folder.mkdir()
    good = read_wav(clips.clean(prompts[0].text, VOICE))
    write_wav(folder / f"{prompts[1].id}.wav", np.zeros(32000, dtype=np.int16))          # silence
    write_wav(folder / f"{prompts[2].id}.wav", np.clip(read_wav(clips.clean(prompts[2].text, VOICE)) * 30.0,
                                                       -32768, 32767))                   # clipped
    write_wav(folder / f"{prompts[3].id}.wav", read_wav(clips.clean(prompts[3].text, VOICE)) * 0.004)  # quiet
    shutil.copy(clips.clean("what is your status", VOICE), folder / f"{prompts[4].id}.wav")  # wrong sentence
    write_wav(folder / f"{prompts[5].id}.wav", good)  # the first prompt's take under another prompt's id
    (folder / f"{prompts[6].id}.wav").write_bytes(b"not a wav file")
    shutil.copy(clips.clean(prompts[7].text, VOICE), folder / f"{prompts[7].id}.wav")  # the only good take
    checker = enrollment.PromptChecker(grammar, prompts)
    reasons = {t.id: t.reason for t in enrollment.read_takes(prompts, folder, checker)}
    assert reasons[prompts[0].id].startswith("missing")
    assert reasons[prompts[1].id].startswith("no speech")
    assert reasons[prompts[2].id].startswith("clipped")
    assert reasons[prompts[3].id].startswith(("too quiet", "no speech"))
    assert reasons[prompts[4].id].startswith("not the prompted sentence")
    assert reasons[prompts[5].id].startswith("not the prompted sentence")
    assert reasons[prompts[6].id].startswith("unreadable")
    assert reasons[prompts[7].id] is None


ACCENT = "espeak:en-029"  # a voice the base model mishears: it rejects several of its takes (issue 12 figures)


def test_takes_the_base_model_missed_are_heard_again_after_adaptation_and_a_wrong_one_still_is_not(
        clips, grammar, tmp_path):
    """An accent is what enrollment is for: the first adaptation, on the takes the base model heard as their
    prompt, hears the others again. A take of another sentence stays rejected: the adapted model still
    decodes it against every prompt, so it hears the sentence it is."""
    require_tool("espeak-ng")
    chosen = choose_prompts(grammar)[:12]
    folder = tmp_path / "accent"
    folder.mkdir()
    for prompt in chosen[:-1]:
        shutil.copy(clips.clean(prompt.text, ACCENT), folder / f"{prompt.id}.wav")
    wrong = chosen[-1]
    shutil.copy(clips.clean("what is your status", ACCENT), folder / f"{wrong.id}.wav")
    base = {t.id: t.reason for t in enrollment.read_takes(chosen, folder, enrollment.PromptChecker(grammar, chosen))}
    missed = {i for i, reason in base.items() if reason and reason.startswith("not the prompted") and i != wrong.id}
    assert missed, f"the premise: the base model rejects some of {ACCENT}'s takes ({base})"

    report = enrollment.build_profile("accent", folder, chosen, grammar, root=tmp_path / "voices")
    again = set(report.details["heard_again"])
    assert again and again <= missed
    assert [r["id"] for r in report.rejected] == sorted(missed - again) + [wrong.id]
    assert report.rejected[-1]["reason"].startswith("not the prompted sentence")
    meta = json.loads((Path(report.path) / "profile.json").read_text())
    assert set(meta["figures"]["heard_again"]) == again and report.used == len(chosen) - 1 - len(missed - again)
    assert {f"{i}.wav" for i in again} <= {f.name for f in (Path(report.path) / "recordings").iterdir()}
    assert [c["colour"] for c in meta["noise_copies"]] == [c.colour for c in DEFAULT_COPIES]


def test_a_training_session_keeps_the_takes_the_base_model_missed_for_the_build_to_hear_again(
        clips, grammar, tmp_path):
    """The microphone flow (CLI and screen) records through ``TrainingSession.record``: a take rejected only
    because the base model did not hear its prompt is kept aside, its prompt is still asked next time, and
    the build hears it again with the adapted model."""
    require_tool("espeak-ng")
    chosen = choose_prompts(grammar)[:12]
    session = TrainingSession("accent", chosen, grammar, root=tmp_path / "voices")
    takes = {p.id: session.record(p, read_wav(clips.clean(p.text, ACCENT))) for p in chosen}
    missed = {i for i, t in takes.items() if t.reason is not None}
    assert missed and all(takes[i].reason.startswith("not the prompted sentence") for i in missed)
    assert {p.id for p in session.remaining()} == missed  # asked again next time
    assert all(session.doubtful_path(p).exists() != session.take_path(p).exists() for p in chosen)

    report = session.build()
    assert set(report.details["heard_again"]) <= missed and report.details["heard_again"]
    assert report.used == len(chosen) - len(missed) + len(report.details["heard_again"])
    assert not session.directory.exists()  # the pending takes go once the profile is installed


def test_too_few_usable_takes_exit_1_and_leave_the_existing_profile_alone(built, takes_dir, prompts, tmp_path):
    home, report = built
    folder = tmp_path / "few"
    folder.mkdir()
    for prompt in prompts[:3]:
        shutil.copy(takes_dir / f"{prompt.id}.wav", folder / f"{prompt.id}.wav")
    before = {p: p.read_bytes() for p in Path(report["path"]).rglob("*") if p.is_file()}
    out = armconsole("train", "tester", "--from", str(folder), "--count", str(COUNT), data_home=home)
    assert out.returncode == 1
    assert f"at least {enrollment.MIN_USABLE}" in out.stderr and "missing" in out.stderr
    assert {p: p.read_bytes() for p in Path(report["path"]).rglob("*") if p.is_file()} == before
    out = armconsole("train", "newbie", "--from", str(folder), "--count", str(COUNT), "--json", data_home=home)
    assert out.returncode == 1 and not (home / "armconsole" / "voices" / "newbie").exists()
    assert json.loads(out.stdout)["profile"] == "newbie"


def test_a_profile_loads_from_disk_changes_decoding_and_survives_a_restart(clips, grammar, data_home):
    base = recognizers.create("pocketsphinx", grammar)
    adapted = recognizers.create("pocketsphinx", grammar, profile="tester")
    assert adapted.profile == "tester" and adapted.profile_problem is None
    paths = [clips.clean(text, VOICE) for text in TEST_COMMANDS]
    before = [decode_finals(base, p) for p in paths]
    after = [decode_finals(adapted, p) for p in paths]
    assert before != after  # the adaptation is applied: scores (at least) differ
    again = recognizers.create("pocketsphinx", grammar, profile="tester")  # a new process would do the same
    assert [decode_finals(again, p) for p in paths] == after


def _copy_profile(home: Path, name: str) -> Path:
    voices = home / "armconsole" / "voices"
    target = voices / name
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(voices / "tester", target)
    return target


def test_a_corrupt_profile_falls_back_to_the_base_model_naming_the_file(clips, grammar, data_home):
    path = _copy_profile(data_home, "broken")
    (path / "map" / "means").write_text("these are not gaussians\n")
    recognizer = recognizers.create("pocketsphinx", grammar, profile="broken")
    assert recognizer.profile is None
    assert str(path / "map" / "means") in recognizer.profile_problem and "damaged" in recognizer.profile_problem
    assert "base model" in recognizer.profile_problem
    clip = clips.clean("open the gripper", VOICE)
    assert decode_finals(recognizer, clip) == decode_finals(recognizers.create("pocketsphinx", grammar), clip)

    (path / "profile.json").write_text("{not json")
    problem = recognizers.create("pocketsphinx", grammar, profile="broken").profile_problem
    assert str(path / "profile.json") in problem and "unreadable" in problem


def test_a_profile_of_another_base_model_or_missing_is_not_used(grammar, data_home):
    path = _copy_profile(data_home, "foreign")
    meta = json.loads((path / "profile.json").read_text())
    meta["base_model"] = "sha256:0000000000000000"
    (path / "profile.json").write_text(json.dumps(meta))
    recognizer = recognizers.create("pocketsphinx", grammar, profile="foreign")
    assert recognizer.profile is None and "another acoustic model" in recognizer.profile_problem
    missing = recognizers.create("pocketsphinx", grammar, profile="nobody")
    assert missing.profile is None and "no such voice profile" in missing.profile_problem


def test_listen_with_a_bad_profile_says_so_in_one_line_and_goes_on(clips, built):
    home, _ = built
    clip = clips.clean("go to pose three", "flite:slt")
    out = armconsole("listen", "--profile", "nobody", "--json", str(clip), data_home=home)
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stderr.splitlines() if "voice profile" in line]
    assert len(lines) == 1 and "nobody" in lines[0] and "base model" in lines[0]
    assert any(json.loads(line).get("name") == "goto_pose" for line in out.stdout.splitlines())


def test_a_profile_with_vosk_is_a_clear_error(grammar, built, clips):
    with pytest.raises(UserError, match="vosk"):
        recognizers.create("vosk", grammar, "/nonexistent/model", profile="tester")
    home, _ = built
    out = armconsole("listen", "--backend", "vosk", "--profile", "tester", str(clips.clean("wave", VOICE)),
                     data_home=home)
    assert out.returncode != 0 and "cannot be used with vosk" in out.stderr


def test_list_models_and_delete(built):
    home, _ = built
    _copy_profile(home, "spare")
    listing = json.loads(armconsole("train", "--list", "--json", data_home=home).stdout)
    names = {p["name"] for p in listing["profiles"]}
    assert {"tester", "spare"} <= names
    assert "tester" in armconsole("models", data_home=home).stdout
    refused = armconsole("train", "--delete", "spare", data_home=home)  # no terminal to ask in, no --yes
    assert refused.returncode != 0 and "--yes" in refused.stderr
    assert (home / "armconsole" / "voices" / "spare").is_dir()
    assert armconsole("train", "--delete", "spare", "--yes", data_home=home).returncode == 0
    assert not (home / "armconsole" / "voices" / "spare").exists()


def test_a_missing_tool_names_the_debian_package(monkeypatch):
    monkeypatch.setitem(sphinx_adaptation.TOOLS, "bw", ("/nonexistent/sphinxtrain/bw", "sphinxtrain"))
    with pytest.raises(sphinx_adaptation.ToolMissing, match=r"bw \(Debian package sphinxtrain\).*apt install sphinxtrain"):
        sphinx_adaptation.tool_paths()


def test_profile_names_are_checked():
    for bad in ("prompts", "../x", "", "a b"):
        with pytest.raises(profiles.ProfileError):
            profiles.check_name(bad)
    assert profiles.check_name("alice-2") == "alice-2"


def test_add_extends_a_profile_with_new_takes_keeping_the_old_ones(built, takes_dir, prompts, tmp_path):
    home, _ = built
    path = _copy_profile(home, "grow")
    old_meta = json.loads((path / "profile.json").read_text())
    folder = tmp_path / "more"
    folder.mkdir()
    shutil.copy(takes_dir / f"{prompts[0].id}.wav", folder / f"{prompts[0].id}.wav")
    write_wav(folder / f"{prompts[1].id}.wav", np.zeros(16000, dtype=np.int16))  # a bad new take: the old one stays
    out = armconsole("train", "grow", "--add", "--from", str(folder), "--count", str(COUNT), "--json",
                     data_home=home)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["used"] == COUNT
    assert [r["id"] for r in report["rejected"]] == [prompts[1].id]
    meta = json.loads((path / "profile.json").read_text())
    assert meta["created"] == old_meta["created"] and len(meta["prompts"]) == COUNT
    assert armconsole("train", "nobody", "--add", "--from", str(folder), data_home=home).returncode == 1


async def test_a_running_engine_switches_profiles_and_keeps_its_voice_when_one_is_broken(data_home, make_engine,
                                                                                        clips):
    """`use_voice_profile` (the training screen calls it after a build): a new recognizer process with the
    profile replaces the old one; a broken profile leaves the running recognizer and its profile alone."""
    engine, rec = await make_engine()
    assert await engine.play_wav(clips.clean("open the gripper", VOICE), realtime=False)
    first = engine.voice.recognizer_pid
    assert engine.state.voice_profile == ""

    assert await engine.use_voice_profile("tester") is None  # in use
    assert engine.state.voice_profile == "tester" and engine.config.voice.profile == "tester"
    assert engine.voice.recognizer_pid not in (None, first)
    assert rec.of("voice_profile")[-1].data == {"name": "tester"}
    assert await engine.play_wav(clips.clean("close the gripper", VOICE), realtime=False)  # the new one hears

    path = _copy_profile(data_home, "broken-live")
    (path / "map" / "means").write_text("these are not gaussians\n")
    working = engine.voice.recognizer_pid
    problem = await engine.use_voice_profile("broken-live")
    assert problem is not None and str(path / "map" / "means") in problem  # why, for the training screen
    assert engine.voice.recognizer_pid == working and engine.state.voice_profile == "tester"
    assert engine.config.voice.profile == "tester"
    assert any(str(path / "map" / "means") in str(e) for e in engine.state.errors)

    engine.config.voice.backend = "vosk"
    assert "pocketsphinx" in await engine.use_voice_profile("tester")  # profiles are pocketsphinx's
    assert engine.voice.recognizer_pid == working
