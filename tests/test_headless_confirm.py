"""Confirmations in headless scripts (issue 13, section 1): the paper's sequence runs, and a question nobody
can answer fails its line at once instead of waiting out the confirmation timeout.

Real parts: the simulated arm (the firmware's C core on a pty), the link, the grammar, planner and executor.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from console.headless import run_headless
from tests.fixtures.engine import engine_config

pytestmark = pytest.mark.timeout(180)

PAPER = """go home
open the gripper
close the gripper
turn left twenty degrees
elbow up ten degrees
pick
place
dance
go home
"""

#: Grab at home (the fingertip is high above the table), then open: the object would drop.
DROP = "grab it\nopen the gripper\n"


async def run_script(tmp_path: Path, text: str, **options) -> tuple[int, list[dict]]:
    script = tmp_path / "script.txt"
    script.write_text(text)
    out = io.StringIO()
    status = await run_headless(engine_config(tmp_path), script=script, out=out, **options)
    return status, [json.loads(line) for line in out.getvalue().splitlines() if line.strip()]


def gripper_during_each_line(events: list[dict]) -> dict[str, list[int]]:
    """The gripper's pulses on the wire while each line ran, starting from where the line before left it."""
    pulses: list[int] = []
    during: dict[str, list[int]] = {}
    for event in events:
        if event["type"] == "frame":
            pulses.append(event["pulses_us"]["gripper"])
        elif event["type"] == "done":
            during[event["text"]] = pulses
            pulses = pulses[-1:]
    return during


def gripper_after_each_line(events: list[dict]) -> dict[str, int | None]:
    """The gripper's pulse on the wire when each line was done."""
    return {text: (pulses[-1] if pulses else None) for text, pulses in gripper_during_each_line(events).items()}


@pytest.mark.parametrize("yes", [False, True], ids=["asking", "yes-to-all"])
async def test_the_papers_sequence_runs_to_the_end_picking_and_placing(armsim_binary, tmp_path: Path,
                                                                       yes: bool) -> None:
    status, events = await run_script(tmp_path, PAPER, yes=yes)
    done = [e for e in events if e["type"] == "done"]
    assert status == 0, [e for e in events if e["type"] in ("rejected", "error", "confirm")]
    assert [d["text"] for d in done] == PAPER.split("\n")[:-1] and all(d["ok"] for d in done)
    assert not [e for e in events if e["type"] == "confirm"], "placing what it holds is what place is for"
    gripper = gripper_during_each_line(events)
    closed = gripper["close the gripper"][-1]
    assert min(gripper["pick"]) < closed or max(gripper["pick"]) > closed, "pick opened the gripper ..."
    assert gripper["pick"][-1] != gripper["place"][-1], "... closed it on the object, and place let it go"
    assert gripper["place"][-1] == gripper["open the gripper"][-1], "place leaves the gripper open"


async def test_a_question_in_a_script_fails_its_line_at_once_with_the_reason(armsim_binary,
                                                                               tmp_path: Path) -> None:
    status, events = await run_script(tmp_path, DROP + "go home\n", keep_going=True)
    asked = next(e for e in events if e["type"] == "confirm")
    answered = next(e for e in events if e["type"] == "confirmed")
    rejected = next(e for e in events if e["type"] == "rejected")
    assert "drop" in asked["reason"]
    assert answered["answer"] == "no" and answered["by"] == "headless", "refused at once, not timed out"
    assert rejected["text"] == "open the gripper" and "--yes" in rejected["reason"]
    assert "line 'yes'" in rejected["reason"] and asked["reason"] in rejected["reason"]
    assert [(d["text"], d["ok"]) for d in events if d["type"] == "done"] == [
        ("grab it", True), ("open the gripper", False), ("go home", True)]  # --keep-going went on
    assert status == 1
    gripper = gripper_during_each_line(events)
    assert set(gripper["open the gripper"]) == {gripper["grab it"][-1]}, "nothing moved for the refused line"


@pytest.mark.parametrize(("answer", "ok", "opened"), [("yes", True, True), ("cancel", False, False)])
async def test_a_yes_or_cancel_line_answers_the_question_before_it(armsim_binary, tmp_path: Path,
                                                                    answer: str, ok: bool, opened: bool) -> None:
    status, events = await run_script(tmp_path, DROP + f"{answer}\n", keep_going=True)
    answered = next(e for e in events if e["type"] == "confirmed")
    assert answered["by"] == "script" and answered["answer"] == ("yes" if ok else "no")
    done = [(d["text"], d["ok"]) for d in events if d["type"] == "done"]
    assert done == [("grab it", True), ("open the gripper", ok), (answer, True)]
    gripper = gripper_after_each_line(events)
    assert (gripper["open the gripper"] != gripper["grab it"]) is opened
    assert status == (0 if ok else 1)


async def test_yes_to_all_answers_every_question_and_says_so(armsim_binary, tmp_path: Path) -> None:
    status, events = await run_script(tmp_path, DROP, yes=True)
    answered = [e for e in events if e["type"] == "confirmed"]
    assert status == 0
    assert [(a["answer"], a["by"]) for a in answered] == [("yes", "--yes")]
    assert "drop" in answered[0]["reason"], "the log says which question was answered for you"
