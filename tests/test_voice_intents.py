"""Text -> intents with their canonical slots, rejections with reasons, stop words, and ``armconsole say``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.cli import main
from console.intent import Intent, Rejection
from console.voice import intents
from console.voice.grammar import JOG_DIRECTIONS, JOINTS, canonical_problem, default_grammar
from console.voice.intents import parse, stop_word
from tests.helpers import REPO

CASES = [
    # jog {joint, direction, degrees}
    ("turn the base left thirty five degrees", "jog", {"joint": "base", "direction": "left", "degrees": 35}),
    ("move the waist to the right by ninety degrees", "jog",
     {"joint": "base", "direction": "right", "degrees": 90}),
    ("turn right one hundred twenty degrees", "jog", {"joint": "base", "direction": "right", "degrees": 120}),
    ("turn left", "jog", {"joint": "base", "direction": "left", "degrees": 10}),
    ("shoulder up ten degrees", "jog", {"joint": "shoulder", "direction": "up", "degrees": 10}),
    ("elbow up a bit", "jog", {"joint": "elbow", "direction": "up", "degrees": 5}),
    ("move the elbow down a lot", "jog", {"joint": "elbow", "direction": "down", "degrees": 30}),
    ("raise the wrist", "jog", {"joint": "wrist", "direction": "up", "degrees": 10}),
    ("lower the shoulder one degree", "jog", {"joint": "shoulder", "direction": "down", "degrees": 1}),
    ("rotate the wrist clockwise fifteen degrees", "jog",
     {"joint": "wrist_rotate", "direction": "clockwise", "degrees": 15}),
    ("wrist roll left", "jog", {"joint": "wrist_rotate", "direction": "counterclockwise", "degrees": 10}),
    ("twist the wrist rotate counterclockwise", "jog",
     {"joint": "wrist_rotate", "direction": "counterclockwise", "degrees": 10}),
    ("open the claw twenty degrees", "jog", {"joint": "gripper", "direction": "open", "degrees": 20}),
    ("close the hand a little", "jog", {"joint": "gripper", "direction": "close", "degrees": 5}),
    # move {direction, mm}
    ("move left fifty millimeters", "move", {"direction": "left", "mm": 50}),
    ("move the arm up two centimeters", "move", {"direction": "up", "mm": 20}),
    ("go forward", "move", {"direction": "forward", "mm": 20}),
    ("go backwards a bit", "move", {"direction": "back", "mm": 10}),
    ("down three hundred millimeters", "move", {"direction": "down", "mm": 300}),
    ("move right by 15 mm", "move", {"direction": "right", "mm": 15}),
    ("lower the arm 3cm", "move", {"direction": "down", "mm": 30}),
    # move_to {x, y, z}
    ("move to x one hundred fifty y minus twenty z eighty", "move_to", {"x": 150, "y": -20, "z": 80}),
    ("go to position x zero y two hundred and five and z ten millimeters", "move_to",
     {"x": 0, "y": 205, "z": 10}),
    ("go to x 120, y -40, z 60", "move_to", {"x": 120, "y": -40, "z": 60}),
    # gripper {action}
    ("open the gripper", "gripper", {"action": "open"}),
    ("close the claw", "gripper", {"action": "close"}),
    ("gripper open", "gripper", {"action": "open"}),
    ("close the hand all the way", "gripper", {"action": "close"}),
    # goto_pose / save_pose {pose}
    ("go to pose two", "goto_pose", {"pose": "2"}),
    ("pose twelve", "goto_pose", {"pose": "12"}),
    ("go to the tray", "goto_pose", {"pose": "tray"}),
    ("return to position ready", "goto_pose", {"pose": "ready"}),
    ("save this as pose three", "save_pose", {"pose": "3"}),
    ("remember this position as bin", "save_pose", {"pose": "bin"}),
    ("save pose 7", "save_pose", {"pose": "7"}),
    # action {name}
    ("pick it up", "action", {"name": "pick"}),
    ("pick up the block", "action", {"name": "pick"}),
    ("put it down", "action", {"name": "place"}),
    ("grab that", "action", {"name": "grip"}),
    ("hold on to it", "action", {"name": "hold"}),
    ("let go", "action", {"name": "release"}),
    ("do a dance", "action", {"name": "dance"}),
    ("wave hello", "action", {"name": "wave"}),
    ("go home", "action", {"name": "home"}),
    ("park the arm", "action", {"name": "park"}),
    ("nod yes", "action", {"name": "nod"}),
    # speed {percent} | {change}
    ("set the speed to fifty percent", "speed", {"percent": 50}),
    ("speed 80%", "speed", {"percent": 80}),
    ("full speed", "speed", {"percent": 100}),
    ("go faster", "speed", {"change": "faster"}),
    ("slow down", "speed", {"change": "slower"}),
    # no slots
    ("stop", "stop", {}),
    ("stop everything", "stop", {}),
    ("hold", "action", {"name": "hold"}),
    ("hold the object", "action", {"name": "hold"}),
    ("emergency stop", "emergency_stop", {}),
    ("E-stop!", "emergency_stop", {}),
    ("resume", "resume", {}),
    ("carry on", "resume", {}),
    ("status", "status", {}),
    ("where are you?", "status", {}),
    ("what's your position", "status", {}),
    # listen {state}
    ("start listening", "listen", {"state": "on"}),
    ("stop listening", "listen", {"state": "off"}),
    ("microphone off", "listen", {"state": "off"}),
    # confirmation for the engine's questions
    ("yes", "confirm", {}),
    ("do it", "confirm", {}),
    ("never mind", "cancel", {}),
    ("no", "cancel", {}),
]


@pytest.mark.parametrize(("text", "name", "slots"), CASES)
def test_sentences_give_the_canonical_intent_and_slots(text: str, name: str, slots: dict) -> None:
    result = parse(text)
    assert isinstance(result, Intent), result
    assert (result.name, result.slots) == (name, slots)
    assert all(type(v) in (int, str) for v in result.slots.values())


@pytest.mark.parametrize("joint", JOINTS)
def test_every_joint_and_direction_can_be_jogged(joint: str) -> None:
    spoken = {"base": "base", "shoulder": "shoulder", "elbow": "elbow", "wrist": "wrist",
              "wrist_rotate": "wrist rotate", "gripper": "gripper"}[joint]
    for direction in JOG_DIRECTIONS[joint]:
        verb = "twist " if joint == "wrist_rotate" else ""
        if joint == "gripper":
            text = f"{direction} the {spoken} forty degrees"
        else:
            text = f"{verb}the {spoken} {direction} forty degrees"
        assert parse(text) == Intent("jog", {"joint": joint, "direction": direction, "degrees": 40}, 1.0, text)


@pytest.mark.parametrize(("plain", "padded"), [
    ("open the gripper", "please open the gripper"),
    ("open the gripper", "can you open the gripper please"),
    ("turn left", "now turn left thank you"),
    ("elbow up ten degrees", "could you move the elbow up by ten degrees for me"),
    ("stop", "okay stop now"),
    ("move left", "Please, move the arm left."),
])
def test_fillers_do_not_change_the_meaning(plain: str, padded: str) -> None:
    a, b = parse(plain), parse(padded)
    assert isinstance(a, Intent) and isinstance(b, Intent)
    assert (a.name, a.slots) == (b.name, b.slots)


@pytest.mark.parametrize(("text", "reason"), [
    ("make me a sandwich", "no command matches 'make me a sandwich'"),
    ("open the", "no command matches 'open the'"),
    ("turn the base sideways", "no command matches"),
    ("move the elbow left", "no command matches"),          # the elbow bends up and down
    ("please", "no command matches 'please'"),
    ("nod", "no command matches 'nod'"),                    # too close to "no" (cancel) to move the arm
    ("turn left thirty five", "no command matches"),        # an amount needs its unit
    ("turn the base left five hundred degrees", "amount 500 degrees is out of range (1 to 180 degrees)"),
    ("move up forty centimeters", "amount 40 centimeters is out of range (1 to 30 centimeters)"),
    ("speed one hundred fifty percent", "amount 150 percent is out of range (1 to 100 percent)"),
    ("go to pose fifty", "amount 50 is out of range (1 to 20)"),
    ("elbow up zero degrees", "amount 0 degrees is out of range"),
    ("", "the text is empty"),
    ("  ...  ", "the text is empty"),
])
def test_out_of_grammar_text_is_rejected_with_a_reason(text: str, reason: str) -> None:
    result = parse(text)
    assert isinstance(result, Rejection)
    assert reason in result.reason
    assert result.text == text
    assert result.to_json() == {"type": "rejected", "text": text, "reason": result.reason}


def test_intent_json_shape_and_confidence_pass_through() -> None:
    result = parse("Open the gripper", confidence=0.75)
    assert result.to_json() == {"type": "intent", "name": "gripper", "slots": {"action": "open"},
                                "confidence": 0.75, "text": "open the gripper"}


@pytest.mark.parametrize(("partial", "expected"), [
    ("stop", "stop"), ("please sto", None), ("please stop the", "stop"), ("halt", None), ("hold it", None),
    ("freeze everything", None), ("stop listening", "stop"), ("emergency", "emergency_stop"),
    ("emergency stop", "emergency_stop"), ("e stop", "emergency_stop"), ("E-STOP", "emergency_stop"),
    ("abort", "emergency_stop"), ("turn the base left", None), ("stopwatch", None), ("", None),
    ("nonstop", None),
])
def test_stop_words_act_on_partial_results(partial: str, expected: str | None) -> None:
    assert stop_word(partial) == expected


# ------------------------------------------------------------------------------------------ armconsole say

def test_say_json_prints_one_object_and_exits_0(capsys) -> None:
    assert main(["say", "open the gripper", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    assert json.loads(out[0]) == {"type": "intent", "name": "gripper", "slots": {"action": "open"},
                                  "confidence": 1.0, "text": "open the gripper"}


def test_say_rejection_exits_1_with_the_reason(capsys) -> None:
    assert main(["say", "make me a sandwich", "--json"]) == 1
    assert json.loads(capsys.readouterr().out) == {
        "type": "rejected", "text": "make me a sandwich", "reason": "no command matches 'make me a sandwich'"}
    assert main(["say", "make", "me", "a", "sandwich"]) == 1
    assert capsys.readouterr().out == "rejected: no command matches 'make me a sandwich'\n"


def test_say_readable_line(capsys) -> None:
    assert main(["say", "turn", "the", "base", "left", "30", "degrees"]) == 0
    assert capsys.readouterr().out == "intent jog: joint=base direction=left degrees=30\n"


def test_say_uses_grammar_files_from_the_flag_the_config_and_xdg(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("ARMCONSOLE_CONFIG", raising=False)
    (tmp_path / "xdg" / "armconsole").mkdir(parents=True)
    (tmp_path / "xdg" / "armconsole" / "commands.toml").write_text(
        '[[intents.status]]\nsentences = ["how is it going"]\n')
    (tmp_path / "extra.toml").write_text('[[intents.action]]\nslots = { name = "wave" }\nsentences = ["say hi"]\n')
    (tmp_path / "flag.toml").write_text('[[intents.resume]]\nsentences = ["onwards"]\n')
    config = tmp_path / "config.toml"
    config.write_text('[voice]\ngrammar_files = ["extra.toml"]\n')  # relative to the config file
    for text, name in (("how is it going", "status"), ("say hi", "action"), ("onwards", "resume")):
        assert main(["--config", str(config), "say", text, "--grammar", str(tmp_path / "flag.toml"), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["name"] == name


def test_say_reports_a_bad_grammar_file_without_a_traceback(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[[intents.jog]]\nsentences = ["spin (the base"]\n')
    done = subprocess.run([sys.executable, "-m", "console", "say", "stop", "--grammar", str(bad)],
                          capture_output=True, text=True, cwd=REPO, timeout=60)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert f"armconsole: error: grammar file {bad}, line 2: intents.jog[0].sentences[0]: unbalanced '('" \
        in done.stderr


def test_the_pure_modules_import_no_adapters() -> None:
    code = ("import sys, console.voice.intents, console.voice.grammar, console.voice.numbers; "
            "bad = {'textual', 'sounddevice', 'serial', 'vosk', 'pocketsphinx', 'numpy'} & set(sys.modules); "
            "print(sorted(bad))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert done.stdout.strip() == "[]", done.stderr


def test_parse_uses_the_default_grammar_once() -> None:
    assert intents.grammar_module.default_grammar() is intents.grammar_module.default_grammar()


# ------------------------------------------------------------------------------------------ properties

VOCABULARY = sorted(default_grammar().vocabulary())


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(VOCABULARY), min_size=0, max_size=12))
def test_word_salad_is_rejected_or_a_well_formed_intent(words: list[str]) -> None:
    """Any sequence of grammar words: never an exception, never an intent with non-canonical slots."""
    result = parse(" ".join(words))
    if isinstance(result, Intent):
        assert canonical_problem(result.name, result.slots) is None
    else:
        assert result.reason


@pytest.mark.parametrize("typed", [
    "move to x 100 y -50 z 200", "move to x 100 y-50 z 200", "move to x 100 y - 50 z 200",
    "move to x 100 y minus 50 z 200", "Move to x100, y-50, z200.", "move to x 100 y minus fifty z 200",
])
def test_a_minus_sign_is_never_lost_however_it_is_typed(typed: str) -> None:
    """The hyphen rule for words ("tray-2" is "tray 2") took the sign of "y-50": the arm would have gone to
    y = +50. Whisper writes coordinates that way, and so might a person on the command line."""
    got = parse(typed)
    assert isinstance(got, Intent) and (got.name, got.slots) == ("move_to", {"x": 100, "y": -50, "z": 200}), got


def test_hyphens_between_words_still_separate_them() -> None:
    assert default_grammar().normalize("E-stop! tray-2 x-ray") == "e stop tray 2 x ray"


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=60))
def test_any_typed_text_gives_an_answer(text: str) -> None:
    result = parse(text)
    assert isinstance(result, (Intent, Rejection))
    assert stop_word(text) in (None, "stop", "emergency_stop")


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_random_examples_parse_back_for_any_seed(seed: int) -> None:
    for sentence, expected in default_grammar().examples(20, seed=seed):
        got = parse(sentence)
        assert isinstance(got, Intent) and (got.name, got.slots) == (expected.name, expected.slots), sentence
