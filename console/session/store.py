"""Where session logs live, what a new one is called, rotation, and the listing of `armconsole sessions`.

``$XDG_STATE_HOME/armconsole/sessions/<start time>-<pid>.jsonl`` (XDG's default ``~/.local/state``): state,
not data or config, in XDG's words "actions history (logs, history, recently used files, ...)". The start
time is UTC in ISO basic form, so file names sort in the order the sessions began; utterance WAVs
(``[session] record_audio``) are ``<log stem>-u0001.wav`` beside their log and rotate with it.

Rotation runs when a session starts: the oldest logs (and their WAVs) go until at most ``keep - 1`` remain
and they use at most ``max_mb`` together, so with the new one there are ``keep``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from console import __version__
from console.errors import UserError
from console.session.format import FORMAT_VERSION, HEADER_TYPE, NewerFormat, NotASessionLog, parse_lines

LOG_SUFFIX = ".jsonl"

__all__ = ["SessionInfo", "config_digest", "header", "list_sessions", "load", "new_log_path", "resolve",
           "rotate", "session_files", "sessions_dir"]


def sessions_dir() -> Path:
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "armconsole" / "sessions"


def new_log_path(folder: Path, started: float, pid: int) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(started))
    return folder / f"{stamp}-{pid}{LOG_SUFFIX}"


def session_files(log: Path) -> list[Path]:
    """The log and the WAVs recorded beside it."""
    return [log, *sorted(log.parent.glob(f"{log.stem}-u*.wav"))]


def _size(paths: list[Path]) -> int:
    total = 0
    for path in paths:
        try:
            total += path.stat().st_size
        except OSError:
            pass
    return total


def rotate(folder: Path, keep: int, max_mb: float) -> list[Path]:
    """Delete the oldest sessions so ``keep - 1`` remain within ``max_mb``; returns the deleted logs."""
    logs = sorted(folder.glob(f"*{LOG_SUFFIX}"))
    sizes = [_size(session_files(log)) for log in logs]
    budget = max_mb * 1024 * 1024
    deleted = []
    while logs and (len(logs) > keep - 1 or sum(sizes) > budget):
        oldest = logs.pop(0)
        sizes.pop(0)
        for path in session_files(oldest):
            try:
                path.unlink()
            except FileNotFoundError:
                pass
        deleted.append(oldest)
    return deleted


def config_digest(config: Any) -> str:
    """sha256 of the effective config (every section, defaults included): two logs with one digest ran
    with one configuration, whichever file it came from."""
    data = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name != "source"}
    text = json.dumps(data, sort_keys=True, default=lambda v: dataclasses.asdict(v)
                      if dataclasses.is_dataclass(v) else str(v))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def header(config: Any, *, started: float, t0: float, pid: int, port: str | None, sim: bool) -> dict[str, Any]:
    """The first line of a log: what a reader needs to know about the run before its events."""
    return {
        "type": HEADER_TYPE, "t": 0.0, "format": FORMAT_VERSION, "version": __version__,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)), "started_unix": round(started, 3),
        "pid": pid, "port": port, "sim": bool(sim), "baud": config.link.baud, "board": config.link.board,
        "profile": config.voice.profile, "config_file": str(config.source) if config.source else None,
        "config_digest": config_digest(config), "monotonic_t0": round(t0, 6),
    }


def resolve(name: str | os.PathLike[str]) -> Path:
    """A log named by path, or by file name inside the sessions folder; a clear UserError when missing."""
    path = Path(name).expanduser()
    if path.is_file():
        return path
    inside = sessions_dir() / path.name
    if not path.is_absolute() and inside.is_file():
        return inside
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a session log (armconsole sessions lists the logs)")
    raise UserError(f"{path}: no such session log (armconsole sessions lists the logs in {sessions_dir()})")


def load(path: Path) -> Any:
    """A log's LogContents; a file that is not a log, or is from a newer console, is a UserError."""
    try:
        with path.open("rb") as handle:
            return parse_lines(handle)
    except NewerFormat as err:
        raise UserError(f"{path}: this session log was written by a newer armconsole ({err}): upgrade to "
                        f"replay it") from None
    except NotASessionLog as err:
        raise UserError(f"{path}: not an armconsole session log ({err})") from None
    except OSError as err:
        raise UserError(f"{path}: cannot read the session log: {err.strerror or err}") from None


@dataclass
class SessionInfo:
    """One row of `armconsole sessions`."""

    name: str
    started: str
    length_s: float
    commands: int
    errors: int
    skipped: int
    size_bytes: int
    problem: str = ""

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def list_sessions(folder: Path | None = None) -> list[SessionInfo]:
    """Every log in the folder, oldest first; a log that cannot be read is listed with its problem."""
    folder = folder or sessions_dir()
    rows = []
    for log in sorted(folder.glob(f"*{LOG_SUFFIX}")):
        size = _size(session_files(log))
        try:
            with log.open("rb") as handle:
                contents = parse_lines(handle)
        except (NewerFormat, NotASessionLog, OSError) as err:
            rows.append(SessionInfo(log.name, "", 0.0, 0, 0, 0, size, str(err)))
            continue
        events = contents.events
        rows.append(SessionInfo(
            log.name, str(contents.header.get("started", "")), round(contents.duration_s, 1),
            sum(1 for e in events if e["type"] == "intent"), sum(1 for e in events if e["type"] == "error"),
            len(contents.skipped), size))
    return rows
