"""The SSC-32 ASCII codec: the lines we send parse back the way the board reads them; replies never raise."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.link import ssc32

pulse = st.one_of(st.just(0), st.integers(ssc32.MIN_PULSE, ssc32.MAX_PULSE))


def test_group_move_is_the_documented_text():
    assert ssc32.group_move([1500, 1600, 700, 2400, 1500, 0], 1000) == (
        b"#0P1500#1P1600#2P700#3P2400#4P1500#5P0T1000\r"
    )
    assert ssc32.group_move({3: 1200}, speeds={3: 500}) == b"#3P1200S500\r"


def test_stop_limp_and_queries():
    assert ssc32.stop([0, 1]) == b"STOP 0 STOP 1\r"
    assert ssc32.parse_command(ssc32.stop([0, 1])) == ("STOP", [0, 1])
    assert ssc32.limp(range(3)) == b"#0P0#1P0#2P0\r"
    assert ssc32.query_moving() == b"Q\r"
    assert ssc32.query_pulses([0, 5]) == b"QP0QP5\r"
    assert ssc32.query_version() == b"VER\r"
    assert ssc32.cancel() == b"\x1b"


@pytest.mark.parametrize(
    "call",
    [
        lambda: ssc32.group_move([1500, 3000]),
        lambda: ssc32.group_move([1500, 200]),
        lambda: ssc32.group_move({40: 1500}),
        lambda: ssc32.group_move([]),
        lambda: ssc32.group_move([1500], move_ms=-1),
        lambda: ssc32.query_pulses([]),
    ],
)
def test_bad_commands_are_refused_before_they_reach_the_wire(call):
    with pytest.raises(ValueError):
        call()


@settings(deadline=None)  # a loaded CI machine must not turn slowness into failures
@given(st.dictionaries(st.integers(0, 31), pulse, min_size=1, max_size=8), st.none() | st.integers(0, 65535))
def test_group_move_round_trips_through_the_board_parser(pulses, move_ms):
    line = ssc32.group_move(pulses, move_ms)
    assert line.endswith(b"\r") and line.count(b"\r") == 1
    parsed = ssc32.parse_command(line)
    assert parsed == ssc32.GroupMove(pulses, move_ms, {})


def test_board_parser_accepts_free_case_and_spaces():
    assert ssc32.parse_command("#1 p1500 #2P 900 t500") == ssc32.GroupMove({1: 1500, 2: 900}, 500, {})
    assert ssc32.parse_command("qp 1 qp 2") == ("QP", [1, 2])
    assert ssc32.parse_command("stop 3") == ("STOP", 3)


def test_reply_parser_matches_answers_to_questions_in_order():
    parser = ssc32.ReplyParser()
    parser.expect_moving()
    parser.expect_pulses([0, 1, 2])
    parser.expect_version()
    replies = parser.feed(b"+" + bytes([150, 60]))
    assert replies == [ssc32.MovingReply(True)]
    replies = parser.feed(bytes([240]) + b"SSC32-1.06XE\r")
    assert replies == [ssc32.PulsesReply({0: 1500, 1: 600, 2: 2400}), ssc32.VersionReply("SSC32-1.06XE")]
    assert parser.pending == 0 and parser.errors == 0


def test_unasked_and_malformed_replies_are_counted_not_delivered():
    parser = ssc32.ReplyParser()
    assert parser.feed(b"xyz") == []
    assert parser.errors == 3
    parser.expect_moving()
    assert parser.feed(b"?") == []
    assert parser.errors == 4


def test_an_answer_given_up_on_is_counted_late_and_never_delivered():
    parser = ssc32.ReplyParser()
    parser.expect_pulses([0, 1])
    parser.feed(bytes([150]))  # half an answer, then the transport gives up on it
    parser.give_up()
    assert parser.feed(bytes([60])) == []  # the rest comes after all: it may be stale, and it is no garbage
    assert parser.late == 1 and parser.errors == 0 and parser.pending == 0
    parser.forget_late()
    parser.expect_moving()
    assert parser.feed(b"+") == [ssc32.MovingReply(True)]


def test_forgetting_an_unanswered_question_lines_later_replies_up():
    parser = ssc32.ReplyParser()
    parser.expect_pulses([0, 1])
    parser.feed(bytes([150]))  # half an answer, then silence
    parser.give_up()
    parser.forget_late()
    parser.expect_moving()
    assert parser.feed(b".") == [ssc32.MovingReply(False)]
    assert parser.late == 0 and parser.errors == 0


def test_a_question_asked_after_giving_up_is_not_late():
    parser = ssc32.ReplyParser()
    parser.expect_moving()
    parser.give_up()
    parser.expect_version()  # asked after giving up on the Q: its answer is wanted
    assert parser.feed(b".SSC32-1.06XE\r") == [ssc32.VersionReply("SSC32-1.06XE")]
    assert parser.late == 1 and parser.errors == 0


@settings(deadline=None)  # a loaded CI machine must not turn slowness into failures
@given(st.binary(max_size=300), st.lists(st.sampled_from(["Q", "QP", "VER"]), max_size=10))
def test_arbitrary_reply_bytes_never_raise(data, questions):
    parser = ssc32.ReplyParser()
    for q in questions:
        {"Q": parser.expect_moving, "VER": parser.expect_version}.get(q, lambda: parser.expect_pulses([0, 1]))()
    parser.feed(data)
