"""Saving a calibration into the config file the console was started with: backup, edit, check, replace.

Why here and not in console/arm: it validates the result with the config's own parser and cross-checks
(console.config, console.config_checks), which sit above the pure core.

- The user's file is edited with tomlkit, in place: only the keys of ``[servo.<joint>]`` and
  ``[joints.<joint>]`` that the calibration sets change; comments, blank lines, other keys and other tables
  stay as written (a new key goes after the table's last entry, before its trailing comments).
- Before anything is written the new text must load and pass every check of ``armconsole config --check``;
  otherwise nothing is written (``CalibrationError`` says why).
- A copy of the old file goes to ``<name>.bak-<YYYYmmdd-HHMMSS>`` beside it (a second one within the same
  second gets ``-2``, ``-3``...), then the new text replaces the file atomically (temp file, fsync, rename).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.items import Table

from console import config_checks
from console.arm.calibration import CalibrationError, joint_table, servo_table
from console.arm.model import JointSpec
from console.arm.poses import atomic_write_text
from console.config import parse_config
from console.errors import ConfigError


@dataclass(frozen=True)
class Saved:
    path: Path
    backup: Path | None  # None when there was no file before


def calibrated_text(old_text: str, specs: Sequence[JointSpec]) -> str:
    """``old_text`` with each joint's calibration keys set (see the module docstring)."""
    doc = tomlkit.parse(old_text)
    for spec in specs:
        _set_keys(doc, "servo", spec.name, servo_table(spec))
        _set_keys(doc, "joints", spec.name, joint_table(spec))
    return doc.as_string()


def check_text(text: str, path: Path) -> None:
    """The checks ``armconsole config --check`` runs; CalibrationError listing the problems."""
    try:
        config = parse_config(text, path, checks=None)
    except ConfigError as err:
        raise CalibrationError(f"the calibrated config would not load: {err}") from err
    problems = config_checks.problems_of(config_checks.run_checks(config, "check"))
    if problems:
        raise CalibrationError("the calibrated config would fail its checks: " + "; ".join(problems))


def save_calibration(path: Path, specs: Sequence[JointSpec], now: dt.datetime | None = None) -> Saved:
    """Back up ``path``, then replace it with the calibrated text (checked first; nothing written if bad)."""
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    new = calibrated_text(old, specs)
    check_text(new, path)
    backup = None
    if path.exists():
        backup = backup_path(path, now or dt.datetime.now())
        atomic_write_text(backup, old)
    atomic_write_text(path, new)
    return Saved(path, backup)


def backup_path(path: Path, now: dt.datetime) -> Path:
    stamp = now.strftime("%Y%m%d-%H%M%S")
    candidate = path.with_name(f"{path.name}.bak-{stamp}")
    n = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.bak-{stamp}-{n}")
        n += 1
    return candidate


def _set_keys(doc: tomlkit.TOMLDocument, table: str, joint: str, values: Mapping[str, Any]) -> None:
    outer = doc.get(table)
    if outer is None:
        outer = tomlkit.table(is_super_table=True)
        doc[table] = outer
    inner = outer.get(joint)
    if inner is None:
        inner = tomlkit.table()
        for key, value in values.items():
            inner.add(key, value)
        inner.add(tomlkit.nl())
        outer[joint] = inner
        return
    if not isinstance(inner, Table):  # an inline table: plain assignment keeps it inline
        for key, value in values.items():
            inner[key] = value
        return
    missing = {key: value for key, value in values.items() if key not in inner}
    for key, value in values.items():
        if key in inner:
            inner[key] = value
    if missing:
        outer[joint] = _with_keys_added(inner, missing)


def _with_keys_added(table: Table, values: Mapping[str, Any]) -> Table:
    """A copy of ``table`` with ``values`` added after its last key (before trailing comments and blank
    lines, which usually introduce the next table)."""
    body = list(table.value.body)
    last = max((i for i, (k, _) in enumerate(body) if k is not None), default=-1)
    fresh = tomlkit.table()
    fresh.trivia.comment_ws, fresh.trivia.comment = table.trivia.comment_ws, table.trivia.comment
    for index, (key, item) in enumerate(body):
        if key is None:
            fresh.add(item)
        else:
            fresh.add(key, item)
        if index == last or (last < 0 and index == -1):
            for new_key, value in values.items():
                fresh.add(new_key, value)
    if last < 0:
        for new_key, value in values.items():
            fresh.add(new_key, value)
    return fresh
