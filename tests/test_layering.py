"""The layering rules of docs/ARCHITECTURE.md, enforced: the pure core stays pure, the engine never imports
the TUI. Each check imports modules in a fresh interpreter and inspects ``sys.modules``, so an indirect import
(a helper that pulls in pyserial) is caught too.

Every module named here must exist: one that moved fails its test (update the list), it never drops out of
the check unseen."""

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


def exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a parent package is missing too
        return False


@pytest.mark.parametrize("module", PURE_CORE)
def test_pure_core_module_imports_no_adapter_library(module):
    assert exists(module), f"{module} is in the pure core's list but does not exist: did it move?"
    leaked = imported_by([module]) & set(FORBIDDEN_IN_CORE)
    assert not leaked, f"{module} pulls in {sorted(leaked)}"


def test_engine_does_not_import_the_tui():
    assert exists("console.engine"), "console.engine does not exist: did it move?"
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
