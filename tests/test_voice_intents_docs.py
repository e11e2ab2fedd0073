"""docs/voice-commands.md stays true: every example row parses as documented, the sample user file loads."""

from __future__ import annotations

import re

import pytest

from console.cli.say import describe
from console.voice import intents
from console.voice.grammar import load_grammar
from tests.helpers import REPO

DOC = (REPO / "docs" / "voice-commands.md").read_text(encoding="utf-8")
TABLE_ROW = re.compile(r"^\| ([a-z0-9][^|]*?) \| ([a-z_]+) \| ([^|]*?) ?\|$", re.M)
ROWS = [row for row in TABLE_ROW.findall(DOC) if row[0] != "sentence"]  # skip the header rows


def test_the_doc_has_examples_of_every_family() -> None:
    assert len(ROWS) >= 80
    assert len({name for _, name, _ in ROWS}) == len({rule.intent for rule in load_grammar().rules})


@pytest.mark.parametrize(("sentence", "name", "slots"), ROWS)
def test_documented_example(sentence: str, name: str, slots: str) -> None:
    expected = f"intent {name}" + (f": {slots.strip()}" if slots.strip() else "")
    assert describe(intents.parse(sentence)) == expected


def test_the_documented_user_file_loads_and_works(tmp_path) -> None:
    sample = DOC.split("What a file may contain:", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    path = tmp_path / "commands.toml"
    path.write_text(sample, encoding="utf-8")
    mine = load_grammar([path])
    assert intents.parse("say hi to everyone", mine).slots == {"name": "wave"}
    assert intents.parse("face left", mine).slots == {"joint": "base", "direction": "left", "degrees": 90}
    assert intents.parse("hey robot serve me some coffee", mine).slots == {"drink": "coffee"}
    assert intents.parse("go to the charging dock", mine).slots == {"pose": "dock"}
    assert intents.parse("pls stop", mine).name == "stop"
    assert intents.stop_word("wait", mine) == "stop"


def test_the_documented_sizes_are_current() -> None:
    grammar = load_grammar()
    commands = re.search(r"spells out \*\*([0-9,]+) different commands\*\*", DOC).group(1)
    assert int(commands.replace(",", "")) == grammar.command_count()
    assert f"{len(grammar.rules)} sentence templates" in DOC
    assert f"vocabulary is {len(grammar.vocabulary())} words" in DOC
    assert f"covering set of {len(grammar.examples())} example sentences" in DOC
