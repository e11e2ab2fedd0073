"""The pose file: round trip, hand edits, validation, corrupt files, and atomic writes under a real crash."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from console.arm import poses
from console.arm.model import ArmModel
from console.arm.poses import PoseError, PoseFileError, PoseStore, SequenceStep
from console.arm.sequence_recorder import SequenceRecorder
from console.errors import UserError
from tests.helpers import REPO

MODEL = ArmModel.lynx6()
HOME = [0.0, 90.0, -90.0, 0.0, 0.0, 30.0]
REACH = [20.0, 60.0, -80.0, -30.0, 10.0, 55.0]


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "armconsole" / "poses.toml"


def test_round_trip_through_a_fresh_store(path):
    store = PoseStore(path, MODEL)
    assert store.names() == []
    store.save("Pose  One", REACH)
    store.save("home", HOME)
    store.save_sequence("demo", [SequenceStep(pose="one"), SequenceStep(joints=HOME, pause_s=0.5)])

    again = PoseStore(path, MODEL)
    assert again.names() == ["home", "pose one"]
    np.testing.assert_allclose(again.get("POSE ONE"), REACH)
    np.testing.assert_allclose(again.get("one"), REACH)  # "pose" may be left out
    assert again.get_sequence("demo") == [SequenceStep(pose="pose one"), SequenceStep(joints=HOME, pause_s=0.5)]
    np.testing.assert_allclose(again.resolve_step(again.get_sequence("demo")[0]), REACH)
    # The file is plain TOML anyone can read.
    data = tomllib.loads(path.read_text())
    assert data["poses"]["pose one"] == REACH
    assert data["sequences"]["demo"][1] == {"joints": HOME, "pause": 0.5}


names = st.text(st.characters(codec="utf-8", categories=("L", "N", "P", "S", "Zs")), min_size=1, max_size=30)
angles = st.tuples(*[st.floats(lo, hi, allow_nan=False) for lo, hi in zip(MODEL.min_deg, MODEL.max_deg)])


@settings(max_examples=60, deadline=None)
@given(entries=st.dictionaries(names, angles, max_size=6))
@example(entries={"0": (0.0, 5.0, 0.0, 0.0, 0.0, 0.0), "1000000": (0.0, 5.0, 0.0, 0.0, 0.0, 0.0)})  # too big to say
@example(entries={"¹": (0.0, 5.0, 0.0, 0.0, 0.0, 0.0)})  # a digit that int() refuses
def test_any_names_and_angles_survive_the_file(tmp_path_factory, entries):
    path = tmp_path_factory.mktemp("p") / "poses.toml"
    store = PoseStore(path)  # no model: any finite angles
    expected = {}
    for name, joints in entries.items():
        if not poses.normalise_name(name):
            continue
        expected[store.save(name, joints)] = joints
    again = PoseStore(path)
    assert again.names() == sorted(expected)
    for name, joints in expected.items():
        np.testing.assert_allclose(again.get(name), joints, atol=0.0005 + 1e-9)


def test_numbers_match_as_digits_or_words(path):
    store = PoseStore(path, MODEL)
    store.save("pose two", REACH)   # typed in the pose editor
    store.save("3", HOME)           # saved by voice: the grammar hears "pose three" as "3"
    np.testing.assert_allclose(store.get("2"), REACH)  # "go to pose two" -> pose "2"
    np.testing.assert_allclose(store.get("pose 2"), REACH)
    np.testing.assert_allclose(store.get("pose three"), HOME)
    np.testing.assert_allclose(store.get("three"), HOME)
    assert store.find("twenty two") is None and store.find("12") is None


def test_unsafe_or_malformed_poses_are_refused_and_nothing_is_written(path):
    store = PoseStore(path, MODEL)
    store.save("home", HOME)
    before = path.read_text()
    with pytest.raises(PoseError, match="shoulder .* below its limit"):
        store.save("bad", [0.0, 0.0, 0.0, 0.0, 0.0, 30.0])
    with pytest.raises(PoseError, match="below the table"):
        store.save("table", [0.0, 79.0, -138.0, -25.0, 0.0, 30.0])
    with pytest.raises(PoseError, match="6 joint angles"):
        store.save("short", [1.0, 2.0])
    with pytest.raises(PoseError, match="empty"):
        store.save("   ", HOME)
    assert path.read_text() == before
    assert store.names() == ["home"]


def test_rename_and_delete_keep_sequences_consistent(path):
    store = PoseStore(path, MODEL)
    store.save("a", HOME)
    store.save("b", REACH)
    store.save_sequence("s", [SequenceStep(pose="a"), SequenceStep(pose="b")])
    store.rename("a", "start")
    assert store.get_sequence("s")[0].pose == "start"
    with pytest.raises(PoseError, match="used by the sequence"):
        store.delete("start")
    store.delete_sequence("s")
    store.delete("start")
    assert PoseStore(path).names() == ["b"]
    with pytest.raises(PoseError, match="don't know a pose named 'zzz'.*known: b"):
        store.get("zzz")
    with pytest.raises(PoseError, match="unknown pose"):
        store.save_sequence("t", [SequenceStep(pose="nope")])


def test_hand_edits_made_while_running_are_kept(path):
    store = PoseStore(path, MODEL)
    store.save("home", HOME)
    text = path.read_text().replace("[poses]\n", "[poses]\nedited = [1.0, 91.0, -91.0, 1.0, 1.0, 31.0]\n")
    path.write_text(text)
    store.save("another", REACH)
    assert PoseStore(path).names() == ["another", "edited", "home"]


COMMENTED = """\
# My arm's poses: the gripper is worn, keep it above 20.
version = 1

[poses]  # degrees
# where it rests
home = [0, 90, -90, 0, 0, 30]  # measured on the bench
reach = [20.0, 60.0, -80.0, -30.0, 10.0, 55.0]

# over the tray
tray = [0.0, 80.0, -100.0, -10.0, 0.0, 40.0]  # do not rename

[sequences]
demo = [
  # out and back
  { pose = "reach", pause = 0.5 },  # slow here
  { pose = "home" },
]  # the demo for visitors
# end of file
"""


def comments(text: str) -> list[str]:
    return [part.split("#", 1)[1].strip() for part in text.splitlines() if "#" in part]


def test_the_users_comments_survive_save_rename_and_delete(path):
    path.parent.mkdir(parents=True)
    path.write_text(COMMENTED)
    store = PoseStore(path, MODEL)

    store.save("above", REACH)  # a new pose goes in name order, after the file's first entry
    store.save("home", [1.0, 90.0, -90.0, 0.0, 0.0, 30.0])  # an overwrite keeps its line's comment
    text = path.read_text()
    assert comments(text) == comments(COMMENTED)
    assert "\nabove = [20.0, 60.0, -80.0, -30.0, 10.0, 55.0]\n# where it rests\nhome = [1.0, 90.0" in text
    assert "home = [1.0, 90.0, -90.0, 0.0, 0.0, 30.0]  # measured on the bench\n" in text
    assert "tray = [0.0, 80.0, -100.0, -10.0, 0.0, 40.0]  # do not rename\n" in text  # untouched: verbatim

    store.rename("reach", "far")  # the entry keeps its place; the sequence step follows it, comment and all
    text = path.read_text()
    assert comments(text) == comments(COMMENTED)
    assert "home = [1.0, 90.0, -90.0, 0.0, 0.0, 30.0]  # measured on the bench\nfar = [20.0" in text
    assert '{ pose = "far", pause = 0.5 },  # slow here\n' in text

    store.delete("above")
    store.delete("tray")  # its own inline comment goes with it; the comment above it is the user's: kept
    text = path.read_text()
    assert comments(text) == [c for c in comments(COMMENTED) if c != "do not rename"]
    assert "above =" not in text and "tray =" not in text

    again = PoseStore(path, MODEL)
    assert again.names() == ["far", "home"]
    np.testing.assert_allclose(again.get("home"), [1.0, 90.0, -90.0, 0.0, 0.0, 30.0])
    assert again.get_sequence("demo") == [SequenceStep(pose="far", pause_s=0.5), SequenceStep(pose="home")]


def test_a_sequence_saved_again_keeps_the_comments_around_it(path):
    path.parent.mkdir(parents=True)
    path.write_text(COMMENTED)
    store = PoseStore(path, MODEL)
    store.save_sequence("demo", [SequenceStep(pose="tray"), SequenceStep(pose="home", pause_s=1.0)])
    store.save_sequence("another", [SequenceStep(joints=HOME)])
    text = path.read_text()
    assert comments(text) == comments(COMMENTED)
    assert PoseStore(path).get_sequence("demo") == [SequenceStep(pose="tray"), SequenceStep(pose="home", pause_s=1)]
    assert text.index("another = [") < text.index("demo = [")


def test_a_file_written_without_a_trailing_newline_takes_a_new_pose(path):
    path.parent.mkdir(parents=True)
    path.write_text("[poses]\nhome = [0, 90, -90, 0, 0, 30]  # no newline after me")
    store = PoseStore(path, MODEL)
    store.save("reach", REACH)
    assert PoseStore(path).names() == ["home", "reach"]
    assert comments(path.read_text()) == ["no newline after me"]


def test_invalid_toml_is_reported_with_its_line_and_moved_aside(path):
    path.parent.mkdir(parents=True)
    broken = 'version = 1\n[poses]\nhome = [0.0, 90.0, -90.0, 0.0, 0.0, 30.0]\none = [1.0, 2.0\n'
    path.write_text(broken)
    store = PoseStore(path, MODEL)
    with pytest.raises(PoseFileError) as info:
        store.load()
    err = info.value
    assert isinstance(err, UserError)
    assert str(path) in str(err) and err.line is not None and f":{err.line}:" in str(err)
    assert err.moved_to is not None and err.moved_to.name.startswith("poses.toml.corrupt-")
    assert err.moved_to.read_text() == broken  # nothing lost
    assert not path.exists()
    # The store goes on with a fresh file and never touches the moved copy.
    store.save("home", HOME)
    assert PoseStore(path).names() == ["home"]
    assert err.moved_to.read_text() == broken


def test_valid_toml_with_a_bad_pose_names_the_line(path):
    path.parent.mkdir(parents=True)
    path.write_text('[poses]\nhome = [0.0, 90.0, -90.0, 0.0, 0.0, 30.0]\n"pose two" = [1, 2, 3]\n')
    with pytest.raises(PoseFileError) as info:
        PoseStore(path).names()
    assert info.value.line == 3
    assert "pose two" in str(info.value) and "6 numbers" in str(info.value)


def test_a_file_broken_by_hand_while_running_is_not_overwritten(path):
    store = PoseStore(path, MODEL)
    store.save("home", HOME)
    path.write_text("this is not = = toml\n")
    with pytest.raises(PoseFileError) as info:
        store.save("new", REACH)
    assert info.value.moved_to.read_text() == "this is not = = toml\n"
    # Saving again writes a fresh file that keeps what the store had loaded before the breakage.
    store.save("new", REACH)
    assert PoseStore(path).names() == ["home", "new"]


CRASH_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from console.arm import poses

    def pause(tmp, final):
        print("between-write-and-rename", tmp, flush=True)
        time.sleep(60)

    poses._before_replace = pause
    store = poses.PoseStore(Path(sys.argv[1]))
    store.save("new pose", [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
""")


def test_a_crash_between_write_and_rename_leaves_the_old_file_intact(path):
    store = PoseStore(path)
    store.save("home", HOME)
    old = path.read_text()
    proc = subprocess.Popen([sys.executable, "-c", CRASH_SCRIPT, str(path)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("between-write-and-rename"), line
        tmp = Path(line.split()[1])
        assert tmp.exists() and "new pose" in tmp.read_text()  # the new text was fully written ...
        os.kill(proc.pid, signal.SIGKILL)  # ... and the process dies before the rename
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert path.read_text() == old
    assert PoseStore(path).names() == ["home"]
    # A stale temp file left by the crash does not confuse the next write.
    store.save("after", REACH)
    assert PoseStore(path).names() == ["after", "home"]


def test_default_path_follows_xdg_and_config(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert poses.default_path() == tmp_path / "armconsole" / "poses.toml"
    assert poses.default_path("~/my poses.toml") == Path.home() / "my poses.toml"


def test_step_by_step_recording():
    rec = SequenceRecorder()
    rec.add(HOME)
    rec.add(REACH, pause_s=1.0)
    rec.add_pose("Home")
    assert rec.steps == [SequenceStep(joints=HOME), SequenceStep(joints=REACH, pause_s=1.0),
                         SequenceStep(pose="home")]


def test_live_recording_samples_on_change_and_merges_a_held_jog():
    rec = SequenceRecorder(min_change_deg=2.0)
    q = np.array(HOME)
    rec.sample(q)
    for _ in range(10):  # a held "base left" jog, 5 degrees a repeat
        q = q + [5.0, 0, 0, 0, 0, 0]
        rec.sample(q)
    assert not rec.sample(q + [0.5, 0, 0, 0, 0, 0])  # below the change threshold: nothing recorded
    for _ in range(4):  # then "shoulder up"
        q = q + [0, 5.0, 0, 0, 0, 0]
        rec.sample(q)
    joints = [s.joints for s in rec.steps]
    assert joints == [tuple(HOME), (50.0, 90.0, -90.0, 0.0, 0.0, 30.0), (50.0, 110.0, -90.0, 0.0, 0.0, 30.0)]


def test_parse_rejects_bad_steps_with_their_line():
    text = '[poses]\na = [0, 90, -90, 0, 0, 30]\n\n[sequences]\ns = [\n  { pose = "a", joints = [1,2,3,4,5,6] },\n]\n'
    with pytest.raises(PoseFileError, match=r":5: step 1 of sequence 's': needs exactly one"):
        poses.parse(text, Path("p.toml"))


@pytest.mark.parametrize(("a", "b"), [
    ("\u00e9", "e\u0301"),  # precomposed and decomposed é
    ("Pose One", "pose  one"),
    ("Straße", "STRASSE"),  # case folding, not only lower case
    ("\u212b", "\u00e5"),  # the Angstrom sign is NFC-equal to å
])
def test_names_that_look_the_same_are_one_pose(path, a, b):
    assert poses.normalise_name(a) == poses.normalise_name(b)
    store = PoseStore(path, MODEL)
    stored = store.save(a, REACH)
    assert store.save(b, HOME) == stored  # the same pose, overwritten: not a second one
    assert store.names() == [stored]
    np.testing.assert_allclose(PoseStore(path).get(a), HOME)
    assert tomllib.loads(path.read_text())["poses"] == {stored: HOME}  # stored normalised


def test_a_hand_written_file_with_two_names_for_one_pose_is_refused_with_the_line(path):
    path.parent.mkdir(parents=True)
    path.write_text('version = 1\n\n[poses]\n"Pose One" = [0, 90, -90, 0, 0, 30]\n'
                    '"pose  one" = [0, 80, -90, 0, 0, 30]\n'
                    '\n[sequences]\ndemo = [{ pose = "home" }]\nDEMO = [{ pose = "home" }]\n')
    with pytest.raises(PoseFileError) as err:
        PoseStore(path, MODEL).load()
    assert err.value.line == 5
    assert str(err.value).startswith(f'{path}:5: pose "pose  one" is the same name as "Pose One" (line 4)')
    assert err.value.moved_to is not None and not path.exists()  # like every broken file: moved aside, kept
    text = '[sequences]\ndemo = [{ pose = "home" }]\n"Demo" = [{ pose = "home" }]\n'
    with pytest.raises(PoseFileError, match=r'^<f>:3: sequence "Demo" is the same name as "demo" \(line 2\)'):
        poses.parse(text, Path("<f>"))


def test_a_pose_file_the_system_will_not_read_is_reported_and_left_in_place(path):
    path.mkdir(parents=True)  # a folder where the file should be
    store = PoseStore(path, MODEL)
    with pytest.raises(PoseFileError, match=r"the pose file is a directory; pose changes are refused"):
        store.load()
    assert store.names() == [] and store.find("home") is None  # reads go on with what the store has
    with pytest.raises(PoseFileError, match="is a directory"):
        store.save("home", HOME)
    assert path.is_dir()  # nothing was moved or replaced


def test_a_pose_file_whose_folder_is_a_file_reads_empty_and_refuses_saves_saying_why(tmp_path):
    blocker = tmp_path / "data"
    blocker.write_text("")
    store = PoseStore(blocker / "armconsole" / "poses.toml", MODEL)
    assert store.names() == []
    with pytest.raises(PoseError) as err:
        store.save("home", HOME)
    assert str(err.value) == (f"{blocker / 'armconsole' / 'poses.toml'}: cannot write the pose file: {blocker} is a "
                              f"file, not a folder; point [poses] file elsewhere or fix its folder")
    assert store.names() == []  # the failed save changed nothing
