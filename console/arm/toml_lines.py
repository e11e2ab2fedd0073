"""Where a key is written in a TOML text: line numbers for messages about a file that parsed but is wrong.

``tomllib`` gives values, not positions; a person fixing their pose file needs the line. These scans are
for messages only (a miss gives no line, never a wrong value): they understand bare, basic and literal keys
under a ``[table]`` header, which is what the files we write and people edit contain.
"""

from __future__ import annotations

import contextlib
import re
import tomllib

_KEY_LINE = re.compile(r"""^\s*("(?:[^"\\]|\\.)*"|'[^']*'|[A-Za-z0-9_-]+)\s*=""")
_HEADER_LINE = re.compile(r"^\s*\[\s*([^\]\s]+)\s*\]")


def key_lines(text: str, table: str) -> dict[str, int]:
    """Where each key of ``[table]`` is first defined: its decoded name -> line number (1-based)."""
    found: dict[str, int] = {}
    current = None
    for number, line in enumerate(text.splitlines(), 1):
        header = _HEADER_LINE.match(line)
        if header:
            current = header.group(1)
            continue
        match = _KEY_LINE.match(line) if current == table else None
        if match:
            with contextlib.suppress(tomllib.TOMLDecodeError):
                name = next(iter(tomllib.loads(f"{match.group(1)} = 0")))
                found.setdefault(name, number)
    return found


def line_of(text: str, key: str) -> int | None:
    """The first line that defines ``key`` (bare or quoted, any table)."""
    pattern = re.compile(r'^\s*(?:"?' + re.escape(key) + r'"?)\s*=', re.IGNORECASE)
    for number, line in enumerate(text.splitlines(), 1):
        if pattern.match(line):
            return number
    return None
