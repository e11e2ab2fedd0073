"""The layering rules of docs/ARCHITECTURE.md, enforced: the pure core stays pure, the engine never imports
the TUI. Each check imports modules in a fresh interpreter and inspects ``sys.modules``, so an indirect import
(a helper that pulls in pyserial) is caught too."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import pytest

PURE_CORE = [
    "console.config",
    "console.errors",
    "console.arm.model",
    "console.arm.kinematics",
    "console.arm.servo",
    "console.arm.safety",
    "console.arm.motion",
    "console.arm.poses",
    "console.arm.actions",
    "console.arm.planner",
    "console.voice.grammar",
    "console.voice.intents",
    "console.voice.numbers",
    "console.link.protocol",
    "console.link.ssc32",
    "console.link.link_types",
    "console.link.send_queue",
]
FORBIDDEN_IN_CORE = ("textual", "sounddevice", "serial", "vosk", "pocketsphinx", "rich")


def imported_by(modules: list[str]) -> set[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}: importlib.import_module(name)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return {name.split(".")[0] for name in json.loads(out)}


def existing(modules: list[str]) -> list[str]:
    return [m for m in modules if importlib.util.find_spec(m) is not None]


def test_the_arm_foundation_exists():
    # The rest of the list grows as layers land; these must always be there.
    assert {"console.arm.kinematics", "console.arm.servo", "console.config"} <= set(existing(PURE_CORE))


@pytest.mark.parametrize("module", existing(PURE_CORE))
def test_pure_core_module_imports_no_adapter_library(module):
    leaked = imported_by([module]) & set(FORBIDDEN_IN_CORE)
    assert not leaked, f"{module} pulls in {sorted(leaked)}"


def test_engine_does_not_import_the_tui():
    if importlib.util.find_spec("console.engine") is None:
        pytest.skip("the engine has not been written yet")
    out = subprocess.run(
        [sys.executable, "-c", "import console.engine, sys, json; print(json.dumps(sorted(sys.modules)))"],
        capture_output=True, text=True, check=True,
    ).stdout
    modules = json.loads(out)
    assert not [m for m in modules if m.startswith("console.tui") or m.split(".")[0] == "textual"]


def test_cli_startup_imports_no_heavy_library():
    # `armconsole ik` must work (and be quick) on a machine without PortAudio or a display.
    leaked = imported_by(["console.cli"]) & {"textual", "sounddevice", "vosk", "pocketsphinx", "serial"}
    assert not leaked
