"""Write new values over a TOML file a person edits, keeping what they wrote around the values.

The pose file is rendered whole from the store (``poses.render``), which is simple and always right, but a
fresh render drops the user's comments. ``merge`` takes the user's text and the fresh render and edits the
user's document (with tomlkit) until its tables hold the fresh values: an entry whose value did not change
keeps its text and comment, a changed one is edited in place, a renamed one keeps its place, a new one goes
in name order, and comments and blank lines stay. The caller checks that the result means what the fresh
render means; this module knows nothing of poses.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import tomlkit
from tomlkit.items import Array, Comment, InlineTable, Item, Key, Table


def merge(old_text: str, fresh_text: str, tables: Iterable[str], normalise: Callable[[str], str],
          renamed: dict[str, str]) -> str:
    """``old_text`` with each of ``tables`` holding ``fresh_text``'s entries (keys compared normalised;
    ``renamed`` maps an old normalised key to its new one). Raises what tomlkit raises."""
    doc, fresh = tomlkit.parse(old_text), tomlkit.parse(fresh_text)
    for name in tables:
        _merge_table(doc, name, fresh[name], normalise, renamed)
    return doc.as_string().strip("\n") + "\n"


def _merge_table(doc: tomlkit.TOMLDocument, name: str, fresh: Table, normalise: Callable[[str], str],
                 renamed: dict[str, str]) -> None:
    old = doc.get(name)
    if not isinstance(old, Table):  # absent, or an inline table: take the fresh one
        if fresh or old is not None:
            doc[name] = fresh
        return
    wanted = {key.key: (key, item) for key, item in fresh.value.body if key is not None}
    body: list[tuple[Key | None, Item]] = []
    placed: set[str] = set()
    for key, item in old.value.body:
        if key is None:
            body.append((None, item))  # a comment or blank line
            continue
        target = renamed.get(normalise(key.key), normalise(key.key))
        if target in wanted and target not in placed:  # else deleted (or a second spelling of one key)
            placed.add(target)
            new_key, new_item = wanted[target]
            body.append((key if normalise(key.key) == target else new_key, _merged(item, new_item)))
    for target in sorted(set(wanted) - placed):
        body.insert(_slot(body, target, normalise), wanted[target])
    table = tomlkit.table()
    for key, item in body:
        if key is None:
            table.add(item)
            continue
        if not item.trivia.trail.endswith("\n"):
            item.trivia.trail += "\n"  # the file's last line had none; an entry may now follow it
        table.add(key, item)
    doc[name] = table


def _slot(body: list[tuple[Key | None, Item]], name: str, normalise: Callable[[str], str]) -> int:
    """Where a new entry goes: before the first entry named after it (and that entry's own comment lines),
    else after the last entry."""
    entries = [i for i, (key, _) in enumerate(body) if key is not None]
    later = [i for i in entries if normalise(body[i][0].key) > name]  # type: ignore[union-attr]
    if not later:
        return entries[-1] + 1 if entries else 0
    i = later[0]
    while i > 0 and body[i - 1][0] is None and isinstance(body[i - 1][1], Comment):
        i -= 1
    return i


def _merged(old: Item, new: Item) -> Item:
    """``old`` changed only where ``new`` differs, so comments inside a list of tables survive (a list of
    numbers is replaced whole: one style for the whole line reads best)."""
    if old.unwrap() == new.unwrap():
        return old
    tables = isinstance(old, Array) and isinstance(new, Array) and all(isinstance(v, InlineTable) for v in old)
    if tables and len(old) == len(new):
        for i, value in enumerate(new):
            if old[i].unwrap() != value.unwrap():
                old[i] = _merged(old[i], value)
        return old
    if isinstance(old, InlineTable) and isinstance(new, InlineTable):
        for key in [k for k in old if k not in new]:
            del old[key]
        for key in new:
            old[key] = _merged(old.value.item(key), new.value.item(key)) if key in old else new.value.item(key)
        return old
    new.trivia.comment_ws, new.trivia.comment = old.trivia.comment_ws, old.trivia.comment
    return new
