"""The interpreter's rules, one test each: stop words on every result (the grammar's, the user's files
included), once per utterance with escalation; finals through rejection, confidence floor and parse; typed
lines; and ``listen``'s events built from its verdicts.

These feed ``SpeechResult`` objects straight to the interpreter: the rules are what is under test here, not
the recognizer, so the exact text and scores of each result are chosen rather than decoded (the same rules
on real audio through pocketsphinx are in tests/test_voice_recognizer_pocketsphinx.py).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from console.voice import grammar as grammar_module
from console.voice import intents
from console.voice.interpreter import MAX_LINE_CHARS, NO_PARSER, Interpreter
from console.voice.listening import Listener
from console.voice.recognizers import SpeechResult

USER_GRAMMAR = """
    [stop_words]
    stop = ["cease"]
    emergency_stop = ["mayday"]

    [[intents.stop]]
    sentences = ["cease [now]"]
"""


@pytest.fixture(scope="module")
def builtin():
    return grammar_module.load_grammar()


@pytest.fixture(scope="module")
def users(tmp_path_factory):
    """The built-in grammar plus a user file that adds the stop words "cease" and "mayday"."""
    path = Path(tmp_path_factory.mktemp("grammar")) / "mine.toml"
    path.write_text(textwrap.dedent(USER_GRAMMAR), encoding="utf-8")
    return grammar_module.load_grammar(grammar_module.user_grammar_files([path]))


def partial(text: str) -> SpeechResult:
    return SpeechResult("partial", text, 0.5, 1.0)


def final(text: str, confidence: float = 0.9, rejected: str | None = None) -> SpeechResult:
    return SpeechResult("final", text, confidence, 2.0, rejected=rejected, speech_end=1.8)


# ---------------------------------------------------------------------- stop words, as results arrive

def test_a_stop_word_in_a_partial_acts_at_once(builtin) -> None:
    heard = Interpreter(builtin).hear(partial("please stop"))
    assert heard.stop == "stop"
    assert heard.intent is None and heard.rejection is None and not heard.is_utterance


def test_the_users_stop_words_act_from_a_partial(builtin, users) -> None:
    """The bug this module was written for: `listen` checked partials against the built-in stop words only."""
    assert Interpreter(users).hear(partial("cease")).stop == "stop"
    assert Interpreter(users).hear(partial("mayday mayday")).stop == "emergency_stop"
    assert Interpreter(builtin).hear(partial("cease")).stop is None  # the rule reads the grammar it is given


def test_a_stop_acts_once_per_utterance(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("stop")).stop == "stop"
    assert interpreter.hear(partial("stop it")).stop is None
    assert interpreter.hear(partial("stop it now stop")).stop is None


def test_an_emergency_stop_after_a_plain_stop_escalates(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("stop")).stop == "stop"
    assert interpreter.hear(partial("stop emergency")).stop == "emergency_stop"
    assert interpreter.hear(partial("stop emergency stop")).stop is None


def test_a_plain_stop_after_an_emergency_stop_adds_nothing(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("emergency")).stop == "emergency_stop"
    assert interpreter.hear(partial("emergency stop")).stop is None


def test_the_next_utterance_starts_clean(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.act_on_stop(partial("stop")) == "stop"
    assert interpreter.close_utterance() == "stop"
    assert interpreter.close_utterance() is None
    assert interpreter.act_on_stop(partial("stop")) == "stop"


def test_a_stop_word_in_a_rejected_final_still_acts(builtin) -> None:
    """Stopping wrongly is the safe error: a stop heard by any path acts, even in a final that is refused."""
    heard = Interpreter(builtin).hear(final("stop the music", rejected="out of grammar"))
    assert heard.stop == "stop"
    assert heard.rejection is not None and heard.intent is None


# ---------------------------------------------------------------------- finals

def test_a_final_the_recognizer_rejected_is_refused_without_parsing(builtin) -> None:
    heard = Interpreter(builtin).final("open the gripper", 0.9, rejected="unsure: the second opinion heard 'nope'")
    assert heard.intent is None
    assert heard.rejection.reason == "not recognized as a command (unsure: the second opinion heard 'nope')"


def test_a_final_below_the_confidence_floor_is_refused(builtin) -> None:
    interpreter = Interpreter(builtin, min_confidence=0.6)
    low = interpreter.final("open the gripper", 0.59)
    assert low.intent is None
    assert low.rejection.reason == "heard with confidence 0.59, below [voice] min_confidence 0.60"
    assert interpreter.final("open the gripper", 0.6).intent.name == "gripper"  # the floor itself passes


def test_an_accepted_final_is_parsed_with_the_recognizers_confidence(builtin) -> None:
    heard = Interpreter(builtin).final("move the elbow up ten degrees", 0.8)
    assert (heard.intent.name, heard.intent.slots) == ("jog", {"joint": "elbow", "direction": "up", "degrees": 10})
    assert heard.intent.confidence == 0.8 and heard.rejection is None and not heard.repeat


def test_a_final_that_is_no_command_is_refused_with_the_grammars_reason(builtin) -> None:
    heard = Interpreter(builtin).final("make me a sandwich", 0.9)
    assert heard.intent is None and heard.is_utterance
    assert heard.rejection.reason == intents.parse("make me a sandwich", builtin).reason


def test_a_wordless_final_is_no_utterance_unless_the_recognizer_rejected_it(builtin) -> None:
    interpreter = Interpreter(builtin, min_confidence=0.5)
    silent = interpreter.final("  ", 0.0)
    assert not silent.is_utterance and silent.intent is None and silent.rejection is None
    placed_nowhere = interpreter.final("", 0.0, rejected="nothing in the command grammar matched")
    assert placed_nowhere.is_utterance
    assert placed_nowhere.rejection.reason == "not recognized as a command (nothing in the command grammar matched)"


def test_a_final_that_is_the_stop_already_acted_on_is_a_repeat(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("stop")).stop == "stop"
    heard = interpreter.hear(final("stop"))
    assert heard.intent.name == "stop" and heard.repeat and heard.stop is None
    # covered by a stronger stop too; and a stop no stop word acted on is no repeat
    assert interpreter.final("stop", 0.9, acted_stop="emergency_stop").repeat
    assert not interpreter.final("stop", 0.9, acted_stop=None).repeat


def test_the_final_is_still_parsed_after_its_stop_word_acted(builtin) -> None:
    """"stop listening": the partial stopped the arm; the final must still turn listening off."""
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("stop")).stop == "stop"
    heard = interpreter.hear(final("stop listening"))
    assert (heard.intent.name, heard.intent.slots, heard.repeat) == ("listen", {"state": "off"}, False)


def test_an_emergency_final_after_a_plain_stop_is_acted_on(builtin) -> None:
    interpreter = Interpreter(builtin)
    assert interpreter.hear(partial("stop")).stop == "stop"
    heard = interpreter.hear(final("emergency stop"))
    assert heard.stop == "emergency_stop"  # its stop word escalates at once ...
    assert heard.intent.name == "emergency_stop" and heard.repeat  # ... so the intent is that same stop


# ---------------------------------------------------------------------- typed lines

def test_a_typed_emergency_stop_word_acts_alone(builtin) -> None:
    heard = Interpreter(builtin).typed("  emergency stop listening ")
    assert heard.stop == "emergency_stop" and heard.intent is None and heard.rejection is None
    assert heard.text == "emergency stop listening" and heard.is_utterance


def test_a_typed_stop_is_done_by_its_intent(builtin) -> None:
    heard = Interpreter(builtin).typed("stop")
    assert heard.stop is None and heard.intent.name == "stop" and not heard.repeat


def test_a_typed_stop_word_acts_and_the_rest_is_parsed(builtin) -> None:
    heard = Interpreter(builtin).typed("stop listening", confidence=0.7)
    assert heard.stop == "stop"
    assert (heard.intent.name, heard.intent.slots, heard.intent.confidence) == ("listen", {"state": "off"}, 0.7)
    refused = Interpreter(builtin).typed("stop the music")
    assert refused.stop == "stop" and refused.intent is None and refused.rejection is not None


def test_a_typed_line_hears_the_users_grammar(users) -> None:
    assert Interpreter(users).typed("cease now").intent.name == "stop"
    assert Interpreter(users).typed("mayday").stop == "emergency_stop"


def test_an_empty_line_is_no_utterance(builtin) -> None:
    heard = Interpreter(builtin).typed("   ")
    assert not heard.is_utterance and heard.stop is None and heard.intent is None and heard.rejection is None


def test_without_a_grammar_stop_words_still_act_and_commands_are_refused() -> None:
    """A broken grammar file leaves the engine without a grammar: stopping must still work."""
    interpreter = Interpreter(None)
    assert interpreter.hear(partial("stop")).stop == "stop"
    assert interpreter.typed("open the gripper").rejection.reason == NO_PARSER
    typed_stop = interpreter.typed("stop")
    assert typed_stop.stop == "stop" and typed_stop.rejection.reason == NO_PARSER
    assert interpreter.final("open the gripper", 0.9).rejection.reason == NO_PARSER


# ---------------------------------------------------------------------- listen's events

def _kinds(events):
    return [(e.type, e.name, e.from_partial) for e in events]


def test_listen_reports_the_users_stop_word_from_the_partial(users) -> None:
    events = Listener(users).events([partial("cease"), final("cease")])
    assert _kinds(events) == [("partial", None, False), ("intent", "stop", True), ("final", None, False)]


def test_listen_reports_what_was_heard_then_the_stop_then_the_verdict(builtin) -> None:
    events = Listener(builtin).events([final("stop the music", rejected="out of grammar")])
    assert _kinds(events) == [("final", None, False), ("intent", "stop", False), ("rejected", None, False)]
    assert events[-1].reason == "not recognized as a command (out of grammar)"
    assert events[0].speech_end == 1.8


def test_listen_reports_an_intent_with_its_slots_and_nothing_for_no_utterance(builtin) -> None:
    events = Listener(builtin, min_confidence=0.5).events([final("open the gripper", 0.8), final("", 0.0)])
    assert _kinds(events) == [("final", None, False), ("intent", "gripper", False), ("final", None, False)]
    intent = events[1]
    assert intent.slots == {"action": "open"} and intent.confidence == 0.8 and intent.intent.name == "gripper"


def test_a_line_too_long_to_be_a_command_is_refused_before_matching(builtin) -> None:
    """A megabyte pasted into a script is refused with its length, and nothing in it acts (not even a stop:
    it is no command at all); the matcher never sees it."""
    line = ("turn left ten degrees and then stop " * 30_000)[: 1_000_000]
    heard = Interpreter(builtin).typed(line)
    assert heard.intent is None and heard.stop is None
    assert heard.rejection is not None and "too long to be a command (1000000 characters" in heard.rejection.reason
    assert len(heard.text) <= MAX_LINE_CHARS + 3  # what is shown is cut, not the megabyte
    longest = max((text for text, _ in builtin.examples(2000, seed=1)), key=len)
    assert len(longest) < MAX_LINE_CHARS  # the bound is far above any real command
    assert Interpreter(builtin).typed(longest).intent is not None
