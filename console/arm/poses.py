"""Named poses and sequences in one human-editable TOML file.

People open this file in an editor ("make pose one a bit higher"), so it must stay short and obvious, and
what they write in it is theirs: a save, rename or delete changes only the entries it is about and keeps the
user's comments, blank lines and order (tomlkit edits the document in place). The schema is tiny::

    # armconsole poses ...
    version = 1

    [poses]
    home = [0.0, 90.0, -90.0, 0.0, 0.0, 30.0]
    "pose one" = [10.0, 80.0, -100.0, -10.0, 0.0, 55.0]

    [sequences]
    demo = [
      { pose = "home" },
      { joints = [20.0, 90.0, -90.0, 0.0, 0.0, 30.0], pause = 0.5 },
    ]

Angles are degrees in the JOINTS order (base, shoulder, elbow, wrist, wrist_rotate, gripper). A sequence step
names a pose (looked up when the sequence plays, so editing the pose edits every sequence that uses it) or
carries its own joints, and may pause after arriving (seconds).

Safety of the file itself:
- Writes are atomic: a temp file in the same folder, fsync, ``os.replace``, fsync of the folder. A crash or
  power cut leaves either the old file or the new one, never half of each.
- Every change re-reads the file first (load, modify, write), so hand edits made while the console runs are
  kept, not overwritten by a stale copy.
- A file that cannot be used (bad TOML, a pose that is not six numbers, two names that are the same name
  once normalised) is reported with its path and line as a ``PoseFileError`` (a ``UserError``), moved aside
  to ``poses.toml.corrupt-<timestamp>`` and never overwritten; the store then starts empty (keeping
  whatever it had already loaded). A file the system will not let us read (permissions, a directory in its
  place) is reported the same way but left where it is, and changes are refused until it is fixed.
- Names are compared and stored normalised (``normalise_name``): Unicode NFC, case-folded, runs of spaces
  collapsed, so "é" typed precomposed or decomposed, "Pose One" and "pose  one" are one pose.
- With a model, a pose is checked against the joint limits and the table before it is saved.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import re
import tempfile
import time
import tomllib
import unicodedata
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from console.arm import safety, toml_lines, toml_merge
from console.arm.model import JOINTS, ArmModel
from console.errors import UserError, one_line

log = logging.getLogger(__name__)

FILE_VERSION = 1
MAX_NAME_LENGTH = 40

HEADER = """\
# armconsole poses and sequences. You may edit this file by hand, comments included: when you save, rename
# or delete a pose, the console changes only that entry.
# Angles in degrees, joint order: base, shoulder, elbow, wrist, wrist_rotate, gripper.
# A sequence step is { pose = "name" } or { joints = [six angles] }, optionally with pause = seconds.
"""

#: Test hook: called between the fsync of the temp file and the rename (the crash test kills us there).
_before_replace: Callable[[Path, Path], None] | None = None


class PoseFileError(UserError):
    """The pose file cannot be used; the message names the file, the line and what happened to it."""

    def __init__(self, message: str, path: Path, line: int | None = None, moved_to: Path | None = None):
        super().__init__(message)
        self.path = path
        self.line = line
        self.moved_to = moved_to


class PoseError(UserError):
    """A pose operation that cannot be done: unknown name, bad name, unsafe joints."""


@dataclass(frozen=True)
class SequenceStep:
    """One step of a sequence: go to a named pose or to explicit joints, then pause ``pause_s`` seconds."""

    pose: str | None = None
    joints: tuple[float, ...] | None = None
    pause_s: float = 0.0

    def __post_init__(self) -> None:
        if (self.pose is None) == (self.joints is None):
            raise ValueError("a sequence step names a pose or gives joints (exactly one of them)")
        if self.joints is not None:
            object.__setattr__(self, "joints", tuple(float(v) for v in self.joints))
        if not (math.isfinite(self.pause_s) and self.pause_s >= 0):
            raise ValueError(f"pause must be a non-negative number of seconds, got {self.pause_s}")

    def describe(self) -> str:
        return self.pose if self.pose is not None else "recorded pose"


def normalise_name(name: str) -> str:
    """The canonical form of a pose or sequence name: Unicode NFC, case-folded, single spaces ("Pose  One" ->
    "pose one"; "e" + combining acute -> "\u00e9"), so that two names that look the same are the same."""
    folded = unicodedata.normalize("NFC", unicodedata.normalize("NFC", str(name)).casefold())
    return " ".join(folded.split())


def check_name(name: str) -> str:
    """Normalise and validate a name the user gave; raise ``PoseError`` with what is wrong."""
    clean = normalise_name(name)
    if not clean:
        raise PoseError("a pose name cannot be empty")
    if len(clean) > MAX_NAME_LENGTH:
        raise PoseError(f"pose name '{clean[:20]}...' is too long (at most {MAX_NAME_LENGTH} characters)")
    if any(not ch.isprintable() for ch in clean):
        raise PoseError("a pose name can only contain printable characters")
    return clean


def default_path(configured: str | os.PathLike[str] | None = None) -> Path:
    """The pose file: the config's [poses] file if set, else $XDG_DATA_HOME/armconsole/poses.toml."""
    if configured:
        return Path(configured).expanduser()
    data_home = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data_home) / "armconsole" / "poses.toml"


class PoseStore:
    """Named poses and sequences backed by one TOML file (see the module docstring for the guarantees).

    Nothing is read until first use; call ``load()`` at start-up to surface a broken file early.
    """

    def __init__(self, path: str | os.PathLike[str], model: ArmModel | None = None) -> None:
        self.path = Path(path)
        self.model = model
        self._poses: dict[str, tuple[float, ...]] = {}
        self._sequences: dict[str, list[SequenceStep]] = {}
        self._stamp: tuple[int, int] | None = None  # (mtime_ns, size) of what we last read or wrote
        self._text: str | None = None  # the file as last read or written: a change is written over it
        self._loaded = False
        self._keep_cache = False  # set after moving a broken file aside: the next write keeps what we had
        self._unreadable = False  # the system refused to read the file: reads serve what we had, writes fail

    # ---------------------------------------------------------------------------------------- reading

    def load(self) -> None:
        """(Re)read the file if it changed on disk. Raises ``PoseFileError`` for a broken file."""
        try:
            st = self.path.stat()
        except (FileNotFoundError, NotADirectoryError):  # not there (yet): the first save creates it
            if not self._keep_cache:
                self._poses, self._sequences = {}, {}
            self._stamp, self._text, self._loaded, self._unreadable = None, None, True, False
            return
        except OSError as err:
            raise self._refused(err) from None
        stamp = (st.st_mtime_ns, st.st_size)
        if self._loaded and stamp == self._stamp and not self._unreadable:
            return
        try:
            text = self.path.read_text(encoding="utf-8")
            poses, sequences = parse(text, self.path)
        except (PoseFileError, UnicodeDecodeError) as err:
            self._loaded = True
            self._keep_cache = True
            self._text = None
            raise self._move_aside(err) from err
        except OSError as err:  # a directory in its place, no permission: nothing to move aside
            raise self._refused(err) from None
        self._poses, self._sequences, self._text = poses, sequences, text
        self._stamp, self._loaded, self._keep_cache, self._unreadable = stamp, True, False, False

    def _refused(self, err: OSError) -> PoseFileError:
        self._loaded, self._keep_cache, self._unreadable, self._text = True, True, True, None
        what = "is a directory" if isinstance(err, IsADirectoryError) else f"cannot be read: {err.strerror or err}"
        return PoseFileError(f"{self.path}: the pose file {what}; pose changes are refused until it is fixed "
                             f"(or point [poses] file elsewhere)", self.path)

    def _move_aside(self, err: Exception) -> PoseFileError:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        aside = self.path.with_name(f"{self.path.name}.corrupt-{stamp}")
        n = 1
        while aside.exists():
            n += 1
            aside = self.path.with_name(f"{self.path.name}.corrupt-{stamp}-{n}")
        line = getattr(err, "line", None)
        where = f"{self.path}:{line}" if line else str(self.path)
        detail = err.args[0] if isinstance(err, PoseFileError) else f"not UTF-8 text ({err})"
        detail = detail.split(": ", 1)[1] if detail.startswith(str(self.path)) else detail
        try:
            os.replace(self.path, aside)
        except OSError as move_err:
            return PoseFileError(f"{where}: {detail}; it could not be moved aside ({move_err}), so pose "
                                 f"changes are refused until it is fixed", self.path, line)
        return PoseFileError(f"{where}: {detail}. The file was moved aside to {aside.name} and poses start "
                             f"from a fresh file; fix it and move it back to restore them",
                             self.path, line, aside)

    def _fresh(self) -> None:
        """Reads see hand edits: ``load`` is one stat() when nothing changed. A file the system refuses to
        read was reported when it happened; reads go on with what the store has (changes still fail)."""
        try:
            self.load()
        except PoseFileError:
            if not self._unreadable:
                raise

    def names(self) -> list[str]:
        self._fresh()
        return sorted(self._poses)

    def find(self, name: str) -> np.ndarray | None:
        """The pose's joints, or None. Tolerant of case, spacing and a leading or missing word "pose"."""
        self._fresh()
        key = self._resolve(self._poses, name)
        return None if key is None else np.array(self._poses[key])

    def get(self, name: str) -> np.ndarray:
        joints = self.find(name)
        if joints is None:
            raise PoseError(f"I don't know a pose named '{normalise_name(name)}'" + self._known(self._poses))
        return joints

    def sequence_names(self) -> list[str]:
        self._fresh()
        return sorted(self._sequences)

    def get_sequence(self, name: str) -> list[SequenceStep]:
        self._fresh()
        key = self._resolve(self._sequences, name, prefix="sequence")
        if key is None:
            raise PoseError(f"I don't know a sequence named '{normalise_name(name)}'"
                            + self._known(self._sequences))
        return list(self._sequences[key])

    def resolve_step(self, step: SequenceStep) -> np.ndarray:
        """Joints a step goes to (a named pose is looked up now, so edits to the pose take effect)."""
        if step.joints is not None:
            return np.array(step.joints)
        return self.get(step.pose or "")

    @staticmethod
    def _resolve(table: dict[str, Any], name: str, prefix: str = "pose") -> str | None:
        """The stored key ``name`` means: exact, with or without the word "pose", numbers as digits or words
        (the grammar hears "go to pose two" as pose "2"; a pose typed as "pose two" must still be found)."""
        clean = normalise_name(name)
        candidates = [clean]
        if clean.startswith(prefix + " "):
            candidates.append(clean[len(prefix) + 1:])
        else:
            candidates.append(f"{prefix} {clean}")
        candidates += [variant for c in list(candidates) for variant in _number_variants(c)]
        for candidate in candidates:
            if candidate in table:
                return candidate
        return None

    @staticmethod
    def _known(table: dict[str, Any]) -> str:
        if not table:
            return " (none saved yet)"
        return f" (known: {', '.join(sorted(table))})"

    # ---------------------------------------------------------------------------------------- writing

    def save(self, name: str, joints: Sequence[float]) -> str:
        """Save (or overwrite) a pose after checking it; returns the stored name."""
        clean = check_name(name)
        values = self._checked_joints(joints, f"pose '{clean}'")
        self._change(lambda: self._poses.__setitem__(clean, values))
        return clean

    def rename(self, old: str, new: str) -> str:
        clean_new = check_name(new)
        renamed: dict[str, str] = {}  # so the entry keeps its place and comments in the file

        def change() -> None:
            key = self._resolve(self._poses, old)
            if key is None:
                raise PoseError(f"I don't know a pose named '{normalise_name(old)}'" + self._known(self._poses))
            if clean_new in self._poses and clean_new != key:
                raise PoseError(f"a pose named '{clean_new}' already exists: delete it first")
            self._poses[clean_new] = self._poses.pop(key)
            renamed[key] = clean_new
            for steps in self._sequences.values():
                for i, step in enumerate(steps):
                    if step.pose == key:
                        steps[i] = SequenceStep(pose=clean_new, pause_s=step.pause_s)

        self._change(change, renamed)
        return clean_new

    def delete(self, name: str) -> str:
        removed: list[str] = []

        def change() -> None:
            key = self._resolve(self._poses, name)
            if key is None:
                raise PoseError(f"I don't know a pose named '{normalise_name(name)}'" + self._known(self._poses))
            users = [seq for seq, steps in self._sequences.items() if any(s.pose == key for s in steps)]
            if users:
                raise PoseError(f"pose '{key}' is used by the sequence(s) {', '.join(sorted(users))}: "
                                f"change or delete them first")
            del self._poses[key]
            removed.append(key)

        self._change(change)
        return removed[0]

    def save_sequence(self, name: str, steps: Iterable[SequenceStep]) -> str:
        clean = check_name(name)
        steps = list(steps)
        if not steps:
            raise PoseError("a sequence needs at least one step")
        for i, step in enumerate(steps, 1):
            if step.joints is not None:
                self._checked_joints(step.joints, f"step {i} of sequence '{clean}'")

        def change() -> None:
            for i, step in enumerate(steps, 1):
                if step.pose is not None and self._resolve(self._poses, step.pose) is None:
                    raise PoseError(f"step {i} of sequence '{clean}' names the unknown pose '{step.pose}'")
            self._sequences[clean] = [
                SequenceStep(pose=self._resolve(self._poses, s.pose), pause_s=s.pause_s) if s.pose else s
                for s in steps
            ]

        self._change(change)
        return clean

    def delete_sequence(self, name: str) -> str:
        removed: list[str] = []

        def change() -> None:
            key = self._resolve(self._sequences, name, prefix="sequence")
            if key is None:
                raise PoseError(f"I don't know a sequence named '{normalise_name(name)}'"
                                + self._known(self._sequences))
            del self._sequences[key]
            removed.append(key)

        self._change(change)
        return removed[0]

    def _checked_joints(self, joints: Sequence[float], what: str) -> tuple[float, ...]:
        values = [float(v) for v in joints]
        if len(values) != len(JOINTS) or not all(math.isfinite(v) for v in values):
            raise PoseError(f"{what} needs {len(JOINTS)} joint angles in degrees, got {list(joints)!r}")
        if self.model is not None:
            problems = safety.check_joints(self.model, values)
            if problems:
                raise PoseError(f"{what} was not saved: {problems[0]}")
        return tuple(round(v, 3) for v in values)  # what the file keeps: 0.001 degree is plenty

    def _change(self, change: Callable[[], None], renamed: dict[str, str] | None = None) -> None:
        """Load (so hand edits survive), apply, write atomically over the file's text (so its comments
        survive). A broken file refuses the change. ``renamed`` maps old pose names to new ones."""
        self.load()
        poses = dict(self._poses)
        sequences = {k: list(v) for k, v in self._sequences.items()}
        try:
            change()
            text = render_over(self._text, self._poses, self._sequences, renamed or {})
            atomic_write_text(self.path, text)
            st = self.path.stat()
        except OSError as err:
            self._poses, self._sequences = poses, sequences
            raise PoseError(f"{self.path}: cannot write the pose file: {_write_problem(self.path, err)}; "
                            f"point [poses] file elsewhere or fix its folder") from None
        except BaseException:
            self._poses, self._sequences = poses, sequences
            raise
        self._stamp, self._text, self._keep_cache = (st.st_mtime_ns, st.st_size), text, False


# -------------------------------------------------------------------------------------------- the file


def parse(text: str, path: Path) -> tuple[dict[str, tuple[float, ...]], dict[str, list[SequenceStep]]]:
    """Read the file's text; raise ``PoseFileError`` naming the line of the first problem."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        match = re.search(r"at line (\d+)", str(err))
        line = int(match.group(1)) if match else max(1, len(text.splitlines()))  # "at end of document"
        message = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(err))
        raise PoseFileError(f"{path}:{line}: invalid TOML: {message}", path, line) from err

    def fail(problem: str, key: str | None = None) -> PoseFileError:
        line = toml_lines.line_of(text, key) if key else None
        where = f"{path}:{line}" if line else str(path)
        return PoseFileError(f"{where}: {problem}", path, line)

    unknown = set(data) - {"version", "poses", "sequences"}
    if unknown:
        key = sorted(unknown)[0]
        raise fail(f"unknown entry '{key}' (the file holds version, [poses] and [sequences])", key)
    version = data.get("version", FILE_VERSION)
    if version != FILE_VERSION:
        raise fail(f"file version {version!r} is not supported (expected {FILE_VERSION})", "version")
    poses: dict[str, tuple[float, ...]] = {}
    pose_table = _table(data, "poses", fail)
    _refuse_duplicates(text, path, "poses", pose_table)
    for name, value in pose_table.items():
        if not _is_joint_list(value):
            raise fail(f"pose '{name}' must be a list of {len(JOINTS)} numbers (degrees)", name)
        poses[normalise_name(name)] = tuple(float(v) for v in value)
    sequences: dict[str, list[SequenceStep]] = {}
    sequence_table = _table(data, "sequences", fail)
    _refuse_duplicates(text, path, "sequences", sequence_table)
    for name, value in sequence_table.items():
        if not isinstance(value, list) or not value:
            raise fail(f"sequence '{name}' must be a non-empty list of steps", name)
        steps = []
        for i, raw in enumerate(value, 1):
            step = _parse_step(raw)
            if isinstance(step, str):
                raise fail(f"step {i} of sequence '{name}': {step}", name)
            steps.append(step)
        sequences[normalise_name(name)] = steps
    return poses, sequences


def _refuse_duplicates(text: str, path: Path, table: str, entries: dict[str, Any]) -> None:
    """Two names that normalise to one ("Pose One" and "pose  one") would silently merge, the last one
    winning: refuse the file and say where the second one is."""
    first: dict[str, str] = {}
    for name in entries:
        key = normalise_name(name)
        if key not in first:
            first[key] = name
            continue
        lines = toml_lines.key_lines(text, table)
        line = lines.get(name)
        where = f"{path}:{line}" if line else str(path)
        earlier = lines.get(first[key])
        at = f" (line {earlier})" if earlier else ""
        what = "pose" if table == "poses" else "sequence"
        # Names that differ only in their Unicode form look identical: show their code points then.
        ascii_only = unicodedata.normalize("NFC", name) == unicodedata.normalize("NFC", first[key])
        this, that = (one_line(json.dumps(n, ensure_ascii=ascii_only)) for n in (name, first[key]))
        raise PoseFileError(f"{where}: {what} {this} is the same name as {that}{at} once case, Unicode form "
                            f"and spaces are normalised; rename or delete one of them", path, line)


def _table(data: dict[str, Any], key: str, fail: Callable[..., PoseFileError]) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise fail(f"'{key}' must be a table ([{key}])", key)
    return value


def _is_joint_list(value: Any) -> bool:
    return (isinstance(value, list) and len(value) == len(JOINTS)
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in value))


def _parse_step(raw: Any) -> SequenceStep | str:
    if not isinstance(raw, dict):
        return "must be a table like { pose = \"name\" }"
    unknown = set(raw) - {"pose", "joints", "pause"}
    if unknown:
        return f"unknown key '{sorted(unknown)[0]}' (steps have pose or joints, and pause)"
    pause = raw.get("pause", 0.0)
    if isinstance(pause, bool) or not isinstance(pause, (int, float)) or not pause >= 0:
        return "pause must be a non-negative number of seconds"
    if ("pose" in raw) == ("joints" in raw):
        return "needs exactly one of pose = \"name\" or joints = [six angles]"
    if "pose" in raw:
        if not isinstance(raw["pose"], str) or not raw["pose"].strip():
            return "pose must be a pose name"
        return SequenceStep(pose=normalise_name(raw["pose"]), pause_s=float(pause))
    if not _is_joint_list(raw["joints"]):
        return f"joints must be a list of {len(JOINTS)} numbers (degrees)"
    return SequenceStep(joints=tuple(raw["joints"]), pause_s=float(pause))


def _key(name: str) -> str:
    if re.fullmatch(r"[A-Za-z0-9_-]+", name):
        return name
    return json.dumps(name, ensure_ascii=False)


def _number(value: float) -> str:
    text = f"{value:.3f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    return "0.0" if text in ("-0.0",) else text


def _joints(values: Sequence[float]) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


def render(poses: dict[str, tuple[float, ...]], sequences: dict[str, list[SequenceStep]]) -> str:
    """The file's text for these poses and sequences (sorted by name, so diffs stay small)."""
    out = [HEADER, f"version = {FILE_VERSION}", "", "[poses]"]
    out += [f"{_key(name)} = {_joints(poses[name])}" for name in sorted(poses)]
    out += ["", "[sequences]"]
    for name in sorted(sequences):
        out.append(f"{_key(name)} = [")
        for step in sequences[name]:
            fields = [f"pose = {json.dumps(step.pose, ensure_ascii=False)}" if step.pose is not None
                      else f"joints = {_joints(step.joints or ())}"]
            if step.pause_s:
                fields.append(f"pause = {_number(step.pause_s)}")
            out.append("  { " + ", ".join(fields) + " },")
        out.append("]")
    return "\n".join(out) + "\n"


def render_over(old_text: str | None, poses: dict[str, tuple[float, ...]],
                sequences: dict[str, list[SequenceStep]], renamed: dict[str, str]) -> str:
    """``render``'s file written over ``old_text``, so that the user's comments survive (see toml_merge).

    The result must read back exactly as ``render``'s does, else ``render``'s text is used (a layout that
    cannot be edited in place): a save never depends on how the user formatted the file.
    """
    fresh_text = render(poses, sequences)
    if not old_text:
        return fresh_text
    try:
        text = toml_merge.merge(old_text, fresh_text, ("poses", "sequences"), normalise_name, renamed)
        if parse(text, Path("<merged>")) == parse(fresh_text, Path("<fresh>")):
            return text
    except Exception:  # noqa: BLE001 - any surprise in the user's layout falls back to the plain file
        log.debug("could not edit the pose file in place; rewriting it", exc_info=True)
    return fresh_text


def _write_problem(path: Path, err: OSError) -> str:
    """Why a write failed, in the user's terms: the folder that is a file says more than "File exists"."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is a file, not a folder"
            break
    if isinstance(err, IsADirectoryError) or path.is_dir():
        return f"{path} is a folder, not a file"
    return str(err.strerror or err)


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` so that a crash at any moment leaves the old file or the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        try:
            os.chmod(tmp, path.stat().st_mode & 0o777)
        except FileNotFoundError:
            os.chmod(tmp, 0o644)
        if _before_replace is not None:
            _before_replace(tmp, path)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


# ------------------------------------------------------------------------------------------- recording


def _number_variants(name: str) -> list[str]:
    """``name`` with a trailing number written the other way: "pose two" -> "pose 2", "2" -> "two"."""
    from console.voice import numbers  # pure, standard library only

    words = name.split()
    out = []
    if words and words[-1].isdecimal():  # isdigit() takes "¹", which int() refuses
        with contextlib.suppress(ValueError):  # too large to say ("pose 1000000"): no spoken variant
            out.append(" ".join(words[:-1] + [numbers.int_to_words(int(words[-1]))]))
    for start in range(len(words)):
        try:
            value = numbers.words_to_int(" ".join(words[start:]))
        except ValueError:
            continue
        out.append(" ".join(words[:start] + [str(value)]))
        break
    return [v for v in out if v != name]
