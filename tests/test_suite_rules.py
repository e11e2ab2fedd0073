"""Rules the suite keeps about itself (issue 10, item 7), checked on its own source so they cannot erode.

A test that skips when a hard dependency is missing turns a broken install into a green run: CI would pass
without ever importing pyserial. Every package the console depends on (pyproject's ``dependencies``) is
imported plainly; ``importorskip`` is for the optional extras alone.
"""

from __future__ import annotations

import re
import tomllib

from tests.helpers import REPO

#: pip names whose import name differs.
IMPORT_NAMES = {"pyserial": "serial", "textual-serve": "textual_serve"}


def hard_dependencies() -> set[str]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    names = {re.split(r"[<>=!~ \[;]", spec, maxsplit=1)[0].strip() for spec in project["dependencies"]}
    return {IMPORT_NAMES.get(name, name.replace("-", "_")) for name in names}


def test_no_test_skips_when_a_hard_dependency_is_missing():
    hard = hard_dependencies()
    assert {"serial", "numpy", "textual", "vosk", "pocketsphinx"} <= hard  # the parse found them
    skips = [(path.name, module)
             for path in sorted((REPO / "tests").rglob("*.py"))
             for module in re.findall(r"importorskip\(\s*['\"]([\w.]+)['\"]", path.read_text())
             if module.split(".")[0] in hard]
    assert skips == [], f"importorskip on a hard dependency (import it instead): {skips}"
