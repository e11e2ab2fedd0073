"""Small helpers shared by the test modules.

``require_tool`` is the project's rule for external tools: a test that needs a
tool may skip only outside CI; in CI (``CI`` set) a missing tool is a failure,
so a broken install step can never turn into a green run.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def in_ci() -> bool:
    return bool(os.environ.get("CI"))


def missing(what: str) -> None:
    """Skip outside CI, fail inside it."""
    if in_ci():
        pytest.fail(f"{what} is required in CI but is missing")
    pytest.skip(f"{what} is not available here")


def require_tool(name: str) -> str:
    """Return the path of an executable on PATH, or skip/fail as the rule says."""
    path = shutil.which(name)
    if path is None:
        missing(f"the tool {name!r}")
    return path  # type: ignore[return-value]


def require_file(path: Path, what: str) -> Path:
    if not path.exists():
        missing(f"{what} ({path})")
    return path
