"""Voice profiles on disk: one directory per enrolled speaker, and what a recognizer needs to use one.

``$XDG_DATA_HOME/armconsole/voices/NAME/`` holds

- ``profile.json``: when it was made, the prompts its recordings say, the base model it adapts (a profile is
  only valid for the acoustic model it was adapted from), the adaptation used and its figures;
- ``recordings/<id>.wav``: the speech the profile was built from (the VAD's speech, as the decoder heard
  it), so it can be rebuilt or extended (``train NAME --add --from DIR``);
- the adaptation itself: ``mllr_matrix`` (a transform of the model's means) and/or ``map/`` (an adapted model
  directory).

A profile is written whole or not at all: it is built in a temporary directory beside the others and renamed
into place, so a failed build never leaves half a profile or touches the one that was there. Reading one
never raises for a damaged or foreign profile: ``resolve`` says what is wrong, and the console goes on with
the base model.

Standard library only (the recognizer backend turns a ``ResolvedProfile`` into decoder options).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from console.errors import UserError

METADATA = "profile.json"
RECORDINGS = "recordings"
MLLR_FILE = "mllr_matrix"
MAP_DIR = "map"
MAP_FILES = ("mdef", "means", "variances", "sendump", "transition_matrices", "feat.params", "noisedict")
FORMAT = 1
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
RESERVED_NAMES = frozenset({"prompts"})


class ProfileError(UserError):
    """A profile name that cannot be used, or one that does not exist where one is required."""


@dataclass(frozen=True)
class ResolvedProfile:
    """A usable profile: where it is and the adaptation files the decoders load."""

    name: str
    path: Path
    mllr: Path | None
    map_dir: Path | None
    metadata: dict[str, Any] = field(default_factory=dict, compare=False)

    def decoder_options(self) -> dict[str, str]:
        """pocketsphinx ``Decoder`` options that apply this profile: the MAP model as ``hmm`` when there is
        one, else the MLLR transform. Side by side on all seven benchmark voices, 40 commands each (docs/voice.md,
        "MAP against MLLR on every voice"): MAP understood 92.9 % clean against MLLR's 80.0 % (the accents most:
        Caribbean 32.5 -> 85 %), 63.6 against 59.6 % at 20 dB, with the same wrong motions (0 clean, 0.7 % at
        20 dB), fewer false stops and every stop heard. Never both: together they added wrong motions."""
        if self.map_dir is not None:
            return {"hmm": str(self.map_dir)}
        if self.mllr is not None:
            return {"mllr": str(self.mllr)}
        return {}


def voices_dir() -> Path:
    """Where profiles live: ``$XDG_DATA_HOME/armconsole/voices`` (``~/.local/share`` when unset)."""
    data_home = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data_home) / "armconsole" / "voices"


def check_name(name: str) -> str:
    """``name`` when it can be a profile's directory name, else ``ProfileError`` saying what is allowed."""
    if name in RESERVED_NAMES or not NAME_PATTERN.match(name):
        raise ProfileError(f"{name!r} cannot be a voice profile name: use letters, digits, '.', '_' or '-' "
                           "(up to 64, starting with a letter or digit), and not " + ", ".join(sorted(RESERVED_NAMES)))
    return name


def profile_dir(name: str, root: Path | None = None) -> Path:
    return (root or voices_dir()) / check_name(name)


def read_metadata(path: Path) -> dict[str, Any]:
    """A profile's ``profile.json``; ``ProfileError`` naming the file and what is wrong with it."""
    meta_path = path / METADATA
    try:
        data = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProfileError(f"{meta_path}: missing (not a voice profile, or an unfinished one)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProfileError(f"{meta_path}: unreadable ({err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("prompts"), list):
        raise ProfileError(f"{meta_path}: not a voice profile of format {FORMAT}")
    return data


def resolve(name: str, base_model: str, root: Path | None = None) -> ResolvedProfile:
    """The profile ``name``, checked against the base model it must adapt; ``ProfileError`` says what is wrong.

    Checks what can be checked without a decoder: the directory, its metadata, the base model's identity,
    and that every adaptation file it lists is there and not empty. A file pocketsphinx then refuses is the
    backend's to report the same way.
    """
    path = profile_dir(name, root)
    if not path.is_dir():
        raise ProfileError(f"{path}: no such voice profile (train one with `armconsole train {name} --from DIR`)")
    metadata = read_metadata(path)
    if metadata.get("base_model") != base_model:
        raise ProfileError(f"{path / METADATA}: built for another acoustic model ({metadata.get('base_model')}, "
                           f"this one is {base_model}); train it again")
    mllr = map_dir = None
    files = metadata.get("adaptation", [])
    if MLLR_FILE in files:
        mllr = path / MLLR_FILE
        _require_file(mllr)
    if MAP_DIR in files:
        map_dir = path / MAP_DIR
        for part in MAP_FILES:
            _require_file(map_dir / part)
    if mllr is None and map_dir is None:
        raise ProfileError(f"{path / METADATA}: lists no adaptation ({MLLR_FILE} or {MAP_DIR}/)")
    for relative, digest in (metadata.get("checksums") or {}).items():
        # pocketsphinx crashes the whole process on some damaged model files: never hand it one
        if file_digest(path / relative) != digest:
            raise ProfileError(f"{path / relative}: damaged (it differs from the file the profile was built with)")
    if not metadata.get("checksums"):
        raise ProfileError(f"{path / METADATA}: has no checksums of its adaptation files; train it again")
    return ResolvedProfile(name, path, mllr, map_dir, metadata)


def _require_file(path: Path) -> None:
    try:
        size = path.stat().st_size
    except OSError:
        raise ProfileError(f"{path}: missing") from None
    if size == 0:
        raise ProfileError(f"{path}: empty")


def list_profiles(root: Path | None = None) -> list[dict[str, Any]]:
    """Every profile directory with its metadata summary, or the problem that makes it unusable."""
    root = root or voices_dir()
    found = []
    for path in sorted(root.iterdir()) if root.is_dir() else []:
        if not path.is_dir() or path.name.startswith("."):
            continue  # temporary build directories start with a dot
        entry: dict[str, Any] = {"name": path.name, "path": str(path)}
        try:
            meta = read_metadata(path)
        except ProfileError as err:
            entry["problem"] = str(err)
        else:
            entry.update({"created": meta.get("created"), "updated": meta.get("updated"),
                          "recordings": len(meta.get("prompts", [])), "adaptation": meta.get("adaptation", []),
                          "base_model": meta.get("base_model")})
        found.append(entry)
    return found


def new_build_dir(name: str, root: Path | None = None) -> Path:
    """An empty directory to build profile ``name`` in, beside the profiles (so the final rename is atomic)."""
    root = root or voices_dir()
    root.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{check_name(name)}.build-", dir=root))


def install(build: Path, name: str, root: Path | None = None) -> Path:
    """Put a finished build in place of profile ``name`` (the old one, if any, goes only once the new one is in)."""
    target = profile_dir(name, root)
    old = None
    if target.exists():
        old = target.with_name(f".{name}.old-{time.time_ns()}")
        os.rename(target, old)
    try:
        os.rename(build, target)
    except OSError:
        if old is not None:
            os.rename(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target


def discard(build: Path) -> None:
    """Remove a build that failed; the profile it was meant to replace is untouched."""
    shutil.rmtree(build, ignore_errors=True)


def delete(name: str, root: Path | None = None) -> Path:
    path = profile_dir(name, root)
    if not path.is_dir():
        raise ProfileError(f"{path}: no such voice profile")
    shutil.rmtree(path)
    return path


def file_digest(path: Path) -> str | None:
    import hashlib

    try:
        return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def adaptation_checksums(path: Path, files: list[str]) -> dict[str, str]:
    """Checksums of every adaptation file under ``path`` (``resolve`` refuses a file that changed)."""
    found: dict[str, str] = {}
    for name in files:
        target = path / name
        for file in sorted([target] if target.is_file() else [p for p in target.rglob("*") if p.is_file()]):
            found[str(file.relative_to(path))] = file_digest(file) or ""
    return found


def write_metadata(path: Path, metadata: dict[str, Any]) -> None:
    (path / METADATA).write_text(json.dumps({"format": FORMAT, **metadata}, indent=2) + "\n", encoding="utf-8")
