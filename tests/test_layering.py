"""The layering rules of docs/ARCHITECTURE.md, enforced.

The rules themselves are import-linter contracts in pyproject.toml (``[tool.importlinter]``): the pure core
imports no I/O library and nothing above it, the engine never imports the TUI, the TUI uses the engine's
interface only. ``lint-imports`` reads every import statement, lazy and TYPE_CHECKING ones included, and
fails on a listed module that does not exist, so a module that moves breaks the test instead of dropping
out of it. Two things it cannot see are checked here too: what importing a layer really loads (importlib
calls, the parent packages' ``__init__`` that Python runs first), and private names reached across
packages, which a test that reads the code with ``ast`` finds.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONSOLE = REPO / "console"
CONTRACTS: list[dict] = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]


def lint_imports() -> str:
    """The console script beside this interpreter (the venv's), else the one on PATH."""
    script = Path(sys.executable).with_name("lint-imports")
    found = str(script) if script.exists() else shutil.which("lint-imports")
    assert found, "lint-imports is missing: import-linter is a dev dependency (pip install -e '.[dev]')"
    return found


def test_the_import_contracts_hold():
    result = subprocess.run([lint_imports(), "--no-cache"], cwd=REPO, capture_output=True, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=300)
    assert result.returncode == 0, f"lint-imports failed:\n{result.stdout}\n{result.stderr}"


# ------------------------------------------------------------------------------ what an import really loads


def modules_of(name: str, as_packages: bool) -> list[str]:
    """The modules a contract's source ``name`` stands for; a name with no file fails the test."""
    path = REPO.joinpath(*name.split("."))
    if path.with_suffix(".py").is_file():
        return [name]
    assert (path / "__init__.py").is_file(), f"{name} is named in a layer contract but does not exist"
    if not as_packages:
        return [name]
    return sorted(module_name(f) for f in path.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def loaded_by(modules: list[str]) -> set[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}: importlib.import_module(name)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)}).stdout
    return set(json.loads(out))


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


# Each contract that forbids indirect imports holds at run time too: importing every source module in a
# fresh interpreter loads none of the forbidden ones (catches importlib and package __init__ side effects).
@pytest.mark.parametrize("contract", [c for c in CONTRACTS if not c.get("allow_indirect_imports")],
                         ids=lambda c: c["name"])
def test_importing_a_layer_loads_nothing_it_may_not_import(contract):
    as_packages = contract.get("as_packages", True)
    sources = [m for name in contract["source_modules"] for m in modules_of(name, as_packages)]
    loaded = loaded_by(sources)
    leaked = sorted(m for m in loaded for f in contract["forbidden_modules"] if _in(m, f))
    assert not leaked, f"importing {contract['source_modules']} loads {leaked}"


def test_cli_startup_imports_no_heavy_library():
    # `armconsole ik` must work (and be quick) on a machine without PortAudio or a display; the subcommands
    # import their adapters lazily, which import-linter counts as imports, so this one is a run-time check.
    leaked = {m.split(".")[0] for m in loaded_by(["console.cli"])}
    assert not leaked & {"textual", "sounddevice", "vosk", "pocketsphinx", "serial"}


# -------------------------------------------------------------------------------------- private names


def package_of(module: str) -> str:
    """The unit whose privates a module may use: its console package (console.arm, console.tui, ...), or a
    top-level module (console.config) on its own."""
    return ".".join(module.split(".")[:2])


def is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


CONSOLE_MODULES = {module_name(p) for p in CONSOLE.rglob("*.py")}


def resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def private_reaches(importer: str, source: str, is_package: bool = False) -> Iterator[tuple[int, str]]:
    """(line, what) for each ``from X import _name``, ``import X._mod`` and ``X._name`` in ``source``,
    X being a module of another console package than ``importer``'s."""

    def crosses(dotted: str) -> bool:
        return _in(dotted, "console") and package_of(dotted) != package_of(importer)

    def private_in(dotted: str) -> bool:
        return any(is_private(part) for part in dotted.split("."))

    tree = ast.parse(source)
    bound: dict[str, str] = {}  # local name -> the console module it stands for
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if crosses(alias.name) and private_in(alias.name):
                    yield node.lineno, f"import {alias.name}"
                name = alias.name if alias.asname else alias.name.split(".")[0]  # what the local name holds
                if _in(name, "console"):
                    bound[alias.asname or name] = name
        elif isinstance(node, ast.ImportFrom):
            module = resolve(importer, is_package, node)
            for alias in node.names:
                if crosses(module) and private_in(f"{module}.{alias.name}"):
                    yield node.lineno, f"from {module} import {alias.name}"
                if f"{module}.{alias.name}" in CONSOLE_MODULES:
                    bound[alias.asname or alias.name] = f"{module}.{alias.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and (dotted := _dotted(node, bound)):
            module, _, name = dotted.rpartition(".")
            if is_private(name) and crosses(module):
                yield node.lineno, dotted


def _dotted(node: ast.Attribute, bound: dict[str, str]) -> str | None:
    """``module.name`` when this attribute chain starts at a name bound to a console module and its last
    link is the first name that is not a module (``console.link.protocol._crc``); None for anything else,
    so that each reach is reported once, at the attribute that names it."""
    parts = [node.attr]
    value = node.value
    while isinstance(value, ast.Attribute):
        parts.append(value.attr)
        value = value.value
    if not isinstance(value, ast.Name) or value.id not in bound:
        return None
    dotted = bound[value.id]
    for i, part in enumerate(reversed(parts)):
        dotted = f"{dotted}.{part}"
        if dotted not in CONSOLE_MODULES:
            return dotted if i == len(parts) - 1 else None
    return None


def test_no_module_reaches_into_another_packages_private_names():
    reaches = [
        f"{path.relative_to(REPO)}:{line}: {what}"
        for path in sorted(CONSOLE.rglob("*.py"))
        for line, what in private_reaches(module_name(path), path.read_text(), path.name == "__init__.py")
    ]
    assert not reaches, "private names used outside their package:\n" + "\n".join(reaches)


def test_the_private_name_check_sees_each_form():
    source = (
        "from console.arm.kinematics import _solve, inverse\n"
        "from console.arm import kinematics as k\n"
        "import console.link.protocol\n"
        "from console.tui.app import _own\n"
        "from . import keymap\n"
        "from ..voice.recognizers import _backend\n"
        "k._clamp(1); k.inverse(); console.link.protocol._crc(b''); keymap._ids\n"
    )
    found = sorted(what for _, what in private_reaches("console.tui.sample", source))
    assert found == sorted(["from console.arm.kinematics import _solve", "console.arm.kinematics._clamp",
                            "console.link.protocol._crc", "from console.voice.recognizers import _backend"])


def test_intent_is_a_leaf_module():
    # The planner, the grammar and the parser all share Intent/Rejection; depending on nothing keeps them apart.
    out = subprocess.run(
        [sys.executable, "-c", "import console.intent, sys, json; print(json.dumps(sorted(sys.modules)))"],
        capture_output=True, text=True, check=True,
    ).stdout
    assert [m for m in json.loads(out) if m.startswith("console.")] == ["console.intent"]
