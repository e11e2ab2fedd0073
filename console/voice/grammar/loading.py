"""Where grammars come from: the built-in ``commands.toml``, the user's files, names known at run time.

The built-in file is package data beside ``console/voice/__init__.py`` (read
through ``importlib.resources``, so it works from a wheel too); a user extends
it with files named in the config or put in ``$XDG_CONFIG_HOME/armconsole/``.
The parser uses one default grammar per process, loaded on first use.

PURE: standard library and the grammar package only.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path

from console.errors import UserError
from console.voice.grammar.builder import Builder
from console.voice.grammar.model import Grammar

BUILTIN_FILE = "commands.toml"


def user_grammar_files(configured: Iterable[str | os.PathLike[str]] = ()) -> list[Path]:
    """The user's grammar files: those the config names (which must exist), then the XDG one if present."""
    files = []
    for name in configured:
        path = Path(name).expanduser()
        if not path.is_file():
            raise UserError(f"grammar file {path} (config [voice] grammar_files) does not exist")
        files.append(path)
    home = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    default = home / "armconsole" / BUILTIN_FILE
    if default.is_file() and default not in files:
        files.append(default)
    return files


@functools.lru_cache(maxsize=1)
def default_grammar() -> Grammar:
    """The built-in grammar, loaded once per process."""
    return load_grammar()


def load_grammar(extra: Iterable[Path | str] = (), builtin: bool = True,
                 names: Mapping[str, Iterable[str]] | None = None) -> Grammar:
    """The built-in ``commands.toml`` extended by ``extra`` files; user sentences are tried first.

    ``builtin=False`` loads only ``extra``: a grammar in another language for
    a non-English vosk model, say. ``names`` adds values only known at run
    time to value lists, e.g. ``{"pose_name": pose_store.names()}`` so a pose
    saved from the keyboard as "tray_2" can be called by voice as "tray two"
    (see ``name_values``). Raises ``UserError`` naming the file, the line
    (where it can be found) and the key for anything wrong in a file.
    """
    builder = Builder()
    if builtin:
        text = resources.files("console.voice").joinpath(BUILTIN_FILE).read_text(encoding="utf-8")
        builder.add(text, f"built-in {BUILTIN_FILE}", user=False)
    for path in extra:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise UserError(f"cannot read grammar file {path}: {err.strerror or err}") from err
        builder.add(text, str(path), user=True)
    for list_name, values in (names or {}).items():
        builder.add_names(list_name, values)
    return builder.build()
