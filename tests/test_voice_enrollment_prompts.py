"""`armconsole train prompts`: the enrollment sentences say every command word, number word and unit, come out
the same every time, short first, and each is a sentence the console understands."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from console.voice import grammar as grammar_module
from console.voice.enrollment_prompts import DEFAULT_COUNT, choose_prompts, missing, targets


@pytest.fixture(scope="module")
def grammar():
    return grammar_module.load_grammar()


@pytest.fixture(scope="module")
def default_prompts(grammar):
    return choose_prompts(grammar)


def test_the_default_prompts_say_every_command_word_number_word_and_unit(grammar, default_prompts):
    assert len(default_prompts) == DEFAULT_COUNT == 31  # 30 until the questions, undo and phrasings of issue 13
    assert missing(grammar, default_prompts) == {"command": set(), "number": set(), "unit": set()}
    wanted = targets(grammar)
    # the targets are the words the arm is told with, not an empty set that is trivially covered
    assert {"elbow", "wrist", "gripper", "clockwise", "stop", "abort", "tray"} <= wanted["command"]
    assert {"one", "nineteen", "ninety", "hundred", "minus", "zero"} <= wanted["number"]
    assert {"degrees", "millimeters", "centimeters", "percent", "times"} <= wanted["unit"]


def test_prompts_are_grammar_sentences_short_first_with_sequential_ids(grammar, default_prompts):
    lengths = [len(p.text.split()) for p in default_prompts]
    assert lengths == sorted(lengths)
    assert [p.id for p in default_prompts] == [f"p{i:02d}" for i in range(1, DEFAULT_COUNT + 1)]
    assert len({p.text for p in default_prompts}) == DEFAULT_COUNT
    for prompt in default_prompts:
        assert isinstance(grammar.match(prompt.text), tuple), prompt.text


def test_prompts_are_deterministic_and_count_is_honoured(grammar, default_prompts):
    assert choose_prompts(grammar) == default_prompts
    assert len(choose_prompts(grammar, 8)) == 8
    longer = choose_prompts(grammar, 45)
    assert len({p.text for p in longer}) == 45  # past full coverage it covers everything a second time


def test_train_prompts_json_from_the_command_line_matches_the_module(default_prompts):
    runs = [subprocess.run([sys.executable, "-m", "console", "train", "prompts", "--json"], capture_output=True,
                           text=True, timeout=120) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), runs[0].stderr
    assert runs[0].stdout == runs[1].stdout  # the same in another process (no hash-order dependence)
    assert json.loads(runs[0].stdout) == {"prompts": [p.to_json() for p in default_prompts]}
    text = subprocess.run([sys.executable, "-m", "console", "train", "prompts", "--count", "3"],
                          capture_output=True, text=True, timeout=120)
    assert text.returncode == 0 and len(text.stdout.splitlines()) == 3
    assert text.stdout.splitlines()[0].startswith("p01  ")
