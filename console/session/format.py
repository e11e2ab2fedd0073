"""PURE: the session log's line format: a header, then one event per line, some of them as deltas.

Why deltas: the engine publishes `state` at 10 Hz and `link` once a second while it runs, and most of each
is what the previous one said (a link's counters, its 60-sample RTT history, the joints that did not move).
Writing them whole costs about 20 MB an hour of motion; writing what changed costs a tenth of that
(benchmarks/session_log_size.py measures it). A delta line says ``"delta": 1`` and holds only the changed
fields: a changed table as ``{"$dict": {changed keys}}``, a list that slid on as ``{"$list": [dropped,
[appended...]]}``, removed keys in ``"$del"``. Every KEYFRAME_EVERY-th line of a type is whole again, so a
corrupt line spoils at most the lines up to the next keyframe, never the rest of the log.

Reading never raises on the log's content: a line that is not JSON (a crash cut it, a disk filled up) is
skipped and counted; only a file that is not a session log at all, or one from a newer format, is refused.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

FORMAT_VERSION = 1
HEADER_TYPE = "session"
#: Types written as deltas against the previous line of the same type.
DELTA_TYPES = frozenset({"state", "link", "frame"})
KEYFRAME_EVERY = 100  # lines of one type between two whole ones

__all__ = ["DELTA_TYPES", "FORMAT_VERSION", "HEADER_TYPE", "Decoder", "Encoder", "LogContents", "NewerFormat",
           "NotASessionLog", "parse_lines"]


class NotASessionLog(ValueError):
    """The first line is not a session header."""


class NewerFormat(ValueError):
    """The log was written by a newer console (its format version is above FORMAT_VERSION)."""

    def __init__(self, version: Any) -> None:
        super().__init__(f"format version {version}; this armconsole reads up to version {FORMAT_VERSION}")
        self.version = version


def _list_delta(old: list[Any], new: list[Any]) -> list[Any] | None:
    """``[dropped, appended]`` when ``new`` is ``old`` slid on (old[dropped:] + appended), else None."""
    for drop in range(len(old) + 1):
        keep = len(old) - drop
        if keep <= len(new) and new[:keep] == old[drop:]:
            return [drop, new[keep:]]
    return None


def _value_delta(old: Any, new: Any) -> Any:
    if isinstance(old, dict) and isinstance(new, dict):
        changed = {k: (_value_delta(old[k], v) if k in old else v) for k, v in new.items()
                   if k not in old or old[k] != v}
        gone = [k for k in old if k not in new]
        out: dict[str, Any] = {"$dict": changed}
        if gone:
            out["$del"] = gone
        return out
    if isinstance(old, list) and isinstance(new, list):
        slid = _list_delta(old, new)
        if slid is not None and len(slid[1]) < len(new):
            return {"$list": slid}
    return new


def _apply_value(old: Any, encoded: Any) -> Any:
    if isinstance(encoded, dict) and "$dict" in encoded and isinstance(old, dict):
        merged = {k: v for k, v in old.items() if k not in encoded.get("$del", ())}
        for key, value in encoded["$dict"].items():
            merged[key] = _apply_value(old.get(key), value)
        return merged
    if isinstance(encoded, dict) and "$list" in encoded and isinstance(old, list):
        drop, added = encoded["$list"]
        return list(old[int(drop):]) + list(added)
    return encoded


class Encoder:
    """Event -> one log line (bytes, with its newline); keeps the last line of each delta type."""

    def __init__(self, t0: float) -> None:
        self.t0 = t0
        self._last: dict[str, dict[str, Any]] = {}
        self._count: dict[str, int] = {}

    def encode(self, type_: str, t: float, data: dict[str, Any], extra: dict[str, Any] | None = None) -> bytes:
        fields = dict(data)
        if extra:
            fields.update(extra)
        fields.pop("type", None)
        fields.pop("t", None)
        line: dict[str, Any] = {"type": type_, "t": round(t - self.t0, 4)}
        if type_ in DELTA_TYPES:
            line.update(self._delta(type_, fields))
        else:
            line.update(fields)
        return (json.dumps(line, separators=(",", ":"), ensure_ascii=False, default=_plain) + "\n").encode()

    def _delta(self, type_: str, fields: dict[str, Any]) -> dict[str, Any]:
        fields = json.loads(json.dumps(fields, default=_plain))  # compare what is written, not live objects
        count = self._count.get(type_, 0)
        self._count[type_] = count + 1
        old = self._last.get(type_)
        self._last[type_] = fields
        if old is None or count % KEYFRAME_EVERY == 0:
            return fields
        out: dict[str, Any] = {"delta": 1}
        for key, value in fields.items():
            if key not in old or old[key] != value:
                out[key] = _value_delta(old.get(key), value)
        gone = [k for k in old if k not in fields]
        if gone:
            out["$del"] = gone
        return out


def _plain(value: Any) -> Any:
    """What json cannot write itself: numpy values and arrays, objects with to_json, anything else as text."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "to_json"):
        return value.to_json()
    return str(value)


class Decoder:
    """Recorded lines -> whole events (deltas expanded against the previous line of their type)."""

    def __init__(self) -> None:
        self._last: dict[str, dict[str, Any]] = {}

    def expand(self, line: dict[str, Any]) -> dict[str, Any]:
        type_ = str(line.get("type", ""))
        if type_ not in DELTA_TYPES:
            return line
        if not line.get("delta"):
            whole = {k: v for k, v in line.items() if k not in ("type", "t")}
        else:
            base = self._last.get(type_, {})
            whole = {k: v for k, v in base.items() if k not in line.get("$del", ())}
            for key, value in line.items():
                if key not in ("type", "t", "delta", "$del"):
                    whole[key] = _apply_value(base.get(key), value)
        self._last[type_] = whole
        return {"type": type_, "t": line.get("t", 0.0), **whole}


@dataclass
class LogContents:
    """A log as read: the header, the events (whole), and the lines that could not be read."""

    header: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)  # 1-based line numbers of unreadable lines

    @property
    def duration_s(self) -> float:
        return float(self.events[-1]["t"]) if self.events else 0.0


def parse_lines(lines: Iterable[bytes | str]) -> LogContents:
    """Read a log's lines. Raises NotASessionLog or NewerFormat for the header; never for a later line."""
    decoder = Decoder()
    contents: LogContents | None = None
    for number, raw in enumerate(lines, start=1):
        text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else raw
        if not text.strip():
            continue
        try:
            line = json.loads(text)
        except ValueError:
            line = None
        if contents is None:
            contents = LogContents(_header(line))
            continue
        if not isinstance(line, dict) or not isinstance(line.get("type"), str) \
                or not isinstance(line.get("t"), (int, float)):
            contents.skipped.append(number)
            continue
        try:
            contents.events.append(decoder.expand(line))
        except (TypeError, ValueError, KeyError, IndexError):  # a delta whose shape was damaged
            contents.skipped.append(number)
    if contents is None:
        raise NotASessionLog("the file is empty")
    return contents


def _header(line: Any) -> dict[str, Any]:
    if not isinstance(line, dict) or line.get("type") != HEADER_TYPE:
        raise NotASessionLog("its first line is not a session header")
    version = line.get("format")
    if not isinstance(version, int) or isinstance(version, bool):
        raise NotASessionLog("its header has no format version")
    if version > FORMAT_VERSION:
        raise NewerFormat(version)
    return line
