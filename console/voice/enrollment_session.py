"""Enrollment by microphone: one prompt at a time, each take checked, kept once accepted, resumable.

``armconsole train NAME`` (console/cli/train_mic.py) and the TUI's training screen both run this flow; only
how they show it differs. Why the pieces are as they are:

- **Takes are kept as they are accepted**, in ``voices/.pending/NAME/`` (a dot directory: never listed as a
  profile), with the session's prompt list beside them. Reading thirty sentences takes minutes and people
  get interrupted: running the flow again continues at the first prompt without a take, with the very
  prompts the session started with (a changed grammar or ``--count`` does not reshuffle them).
- **The raw take is kept**, not the speech cut out of it: the build (``enrollment.build_profile``, the same
  code ``train --from DIR`` runs) checks it again and cuts the speech out itself, so what was accepted here
  is exactly what is built.
- **The microphone and the end of speech are the console's own**: ``MicrophoneSource`` and the recognizers'
  ``UtteranceDetector``. A take ends ``TAKE_GRACE_S`` after the detector's end of speech (a reader pauses at a
  comma longer than a command's speaker does), or ``no_speech_s`` after it began when nothing was said:
  that take is then checked like any other, and rejected as "no speech".
"""

from __future__ import annotations

import json
import os
from collections.abc import AsyncIterator, Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from console.errors import UserError
from console.voice import enrollment, profiles
from console.voice.audio import RATE, AudioBlock, AudioSource, write_wav
from console.voice.enrollment_prompts import DEFAULT_COUNT, Prompt, choose_prompts

PENDING_DIR = ".pending"
SESSION_FILE = "session.json"

NO_SPEECH_S = 8.0
"""How long a take waits for speech before it ends as a silent take (rejected: "no speech")."""

TAKE_GRACE_S = 0.7
"""Silence after the end of speech before the take ends; speech again within it continues the take."""

LEAD_S = 1.0
"""Audio kept from before the speech started (the checks and the build find the speech in it themselves)."""

MAX_TAKE_S = 30.0
"""The longest take (the longest prompt is about 9 s read aloud): noise that never stops ends it."""

MAX_TRIES = 3
"""Rejected takes of one prompt before the flow moves on; the prompt stays missing and is asked next time."""

LevelCallback = Callable[[float, bool], None]
"""Called for every block of a take: its level (dBFS) and whether the detector hears speech."""


def default_name(configured: str = "") -> str:
    """The profile a training screen makes when none is named: the configured one, else the login name (made
    into a valid profile name), else "me"."""
    import getpass
    import re

    if configured:
        return configured
    try:
        login = re.sub(r"[^A-Za-z0-9_.-]", "", getpass.getuser()).lstrip("._-")[:64]
    except (KeyError, OSError):
        login = ""
    return login if login and login not in profiles.RESERVED_NAMES else "me"


def pending_dir(name: str, root: Path | None = None) -> Path:
    return (root or profiles.voices_dir()) / PENDING_DIR / profiles.check_name(name)


class TrainingSession:
    """The prompts of one enrollment and the takes accepted so far (on disk, in ``directory``)."""

    def __init__(self, name: str, prompts: Sequence[Prompt], grammar: Any, root: Path | None = None) -> None:
        self.name = profiles.check_name(name)
        self.prompts = list(prompts)
        self.grammar = grammar
        self.root = root
        self.directory = pending_dir(name, root)
        self._checker: enrollment.PromptChecker | None = None

    @classmethod
    def open(cls, name: str, grammar: Any, count: int | None = None, root: Path | None = None,
             restart: bool = False) -> TrainingSession:
        """The pending session of ``name`` (its own prompts), or a new one of ``count`` prompts.

        A ``count`` that differs from a pending session's is a ``UserError``: silently dropping or adding
        prompts to takes already made would surprise; ``restart`` discards the pending takes instead.
        """
        directory = pending_dir(name, root)
        if restart:
            _remove_tree(directory)
        stored = _read_session(directory)
        if stored is not None:
            if count is not None and count != len(stored):
                raise UserError(f"a training session of {len(stored)} prompts is pending for {name!r} "
                                f"({directory}): leave --count out to continue it, or add --restart to "
                                "start over (its takes are discarded)")
            return cls(name, stored, grammar, root)
        count = DEFAULT_COUNT if count is None else count
        if count < 1:
            raise UserError(f"--count must be at least 1 (got {count})")
        return cls(name, choose_prompts(grammar, count), grammar, root)

    # ----------------------------------------------------------------- where the session is

    def accepted(self) -> list[Prompt]:
        return [p for p in self.prompts if self.take_path(p).exists()]

    def remaining(self) -> list[Prompt]:
        return [p for p in self.prompts if not self.take_path(p).exists()]

    def position(self, prompt: Prompt) -> int:
        """1-based place of ``prompt`` in the session ("3 of 30")."""
        return self.prompts.index(prompt) + 1

    def take_path(self, prompt: Prompt) -> Path:
        return self.directory / f"{prompt.id}.wav"

    @property
    def enough(self) -> bool:
        return len(self.accepted()) >= enrollment.MIN_USABLE

    @property
    def started(self) -> bool:
        """Were takes kept before (a resumed session)?"""
        return bool(self.accepted())

    # ----------------------------------------------------------------- takes (blocking: run them in a thread)

    def check(self, prompt: Prompt, samples: np.ndarray, lost_audio: bool = False) -> enrollment.Take:
        """enrollment.py's checks: no speech, too quiet, clipped, not the prompted sentence; and a take the
        microphone lost audio in (``TakeRecorder.lost_audio``) is never used: adaptation would learn the hole."""
        if lost_audio:
            from console.voice.recognizers.audio_gaps import GAP_REASON

            return enrollment.Take(prompt.id, prompt.text, reason=GAP_REASON)
        return enrollment.check_take(prompt, samples, self.prepare())

    def prepare(self) -> enrollment.PromptChecker:
        """Load the checker's decoder now (about a second), not after the first take."""
        if self._checker is None:
            self._checker = enrollment.PromptChecker(self.grammar, self.prompts)
        return self._checker

    def record(self, prompt: Prompt, samples: np.ndarray, lost_audio: bool = False) -> enrollment.Take:
        """Check a take and keep it: accepted, as the prompt's take; rejected only because the base model did
        not hear its prompt, as the prompt's doubtful take, which the build hears again with the adapted
        model (``enrollment.build_profile``). The prompt of a doubtful take is still asked next time."""
        take = self.check(prompt, samples, lost_audio)
        if take.reason is None:
            self.keep(prompt, samples)
        elif take.unheard is not None:
            self.keep(prompt, samples, doubtful=True)
        return take

    def keep(self, prompt: Prompt, samples: np.ndarray, doubtful: bool = False) -> Path:
        """Store a take (written beside, then renamed: an interrupted write leaves no half take)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        _write_session(self.directory, self.prompts)
        target = self.doubtful_path(prompt) if doubtful else self.take_path(prompt)
        partial = target.with_name(f".{target.name}.part")
        write_wav(partial, samples)
        os.replace(partial, target)
        return target

    def doubtful_path(self, prompt: Prompt) -> Path:
        return self.directory / f"{prompt.id}{enrollment.DOUBTFUL_SUFFIX}"

    def build(self, add: bool = False,
              progress: Callable[[enrollment.Take], None] | None = None) -> enrollment.BuildReport:
        """Build the profile from the accepted takes and the doubtful ones (the same build as ``train
        --from``); the pending takes are removed once the profile is installed, and kept when it fails."""
        prompts = [p for p in self.prompts if self.take_path(p).exists() or self.doubtful_path(p).exists()]
        report = enrollment.build_profile(self.name, self.directory, prompts, self.grammar, add=add,
                                          root=self.root, progress=progress)
        self.discard()
        return report

    def discard(self) -> None:
        _remove_tree(self.directory)


# --------------------------------------------------------------------- recording


class TakeRecorder:
    """One microphone, open for a whole session: takes one after another.

    ``source`` is a ``MicrophoneSource`` (or any ``AudioSource``: the tests' virtual microphone is the real
    one). ``open`` waits for the first block, so a missing device is an ``AudioUnavailable`` there, with the
    microphone's own message.
    """

    def __init__(self, source: AudioSource) -> None:
        self.source = source
        self._blocks: AsyncIterator[AudioBlock] = source.blocks().__aiter__()
        self.lost_audio = False  # the last take lost audio (AudioBlock.gap): its check rejects it

    async def open(self) -> None:
        await self._blocks.__anext__()

    async def take(self, on_level: LevelCallback | None = None, *, no_speech_s: float = NO_SPEECH_S,
                   grace_s: float = TAKE_GRACE_S, max_s: float = MAX_TAKE_S) -> np.ndarray:
        """Record until the end of speech (or ``no_speech_s`` of nothing); returns the raw samples."""
        from console.voice.recognizers.endpointing import SpeechEnd, SpeechStart, UtteranceDetector

        discard = getattr(self.source, "discard_queued", None)
        if discard is not None:
            discard()  # what was heard while the last take was being checked is not this take
        detector = UtteranceDetector()
        self.lost_audio = False
        kept: list[np.ndarray] = []
        seen = kept_samples = 0
        heard = speaking = False
        ended_at: int | None = None
        while True:
            block = await self._blocks.__anext__()
            self.lost_audio = self.lost_audio or block.gap
            kept.append(block.samples)
            seen += block.samples.size
            kept_samples += block.samples.size
            for event in detector.accept(block.samples):
                if isinstance(event, SpeechStart):
                    if not heard:
                        kept, kept_samples = _last_seconds(kept, LEAD_S)
                    heard, speaking, ended_at = True, True, None
                elif isinstance(event, SpeechEnd):
                    speaking, ended_at = False, seen
            if on_level is not None:
                on_level(block.level_dbfs, speaking)
            if (not heard and seen >= no_speech_s * RATE) or kept_samples >= max_s * RATE:
                break
            if ended_at is not None and seen - ended_at >= grace_s * RATE:
                break
        return np.concatenate(kept) if kept else np.zeros(0, dtype=np.int16)

    def close(self) -> None:
        self.source.close()


def _last_seconds(blocks: list[np.ndarray], seconds: float) -> tuple[list[np.ndarray], int]:
    kept: list[np.ndarray] = []
    total = 0
    for block in reversed(blocks):
        if total >= seconds * RATE:
            break
        kept.insert(0, block)
        total += block.size
    return kept, total


# --------------------------------------------------------------------- the session file


def _read_session(directory: Path) -> list[Prompt] | None:
    path = directory / SESSION_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        prompts = [Prompt(str(p["id"]), str(p["text"])) for p in data["prompts"]]
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UserError(f"{path}: unreadable training session ({err}); add --restart to start over") from None
    return prompts or None


def _write_session(directory: Path, prompts: Sequence[Prompt]) -> None:
    path = directory / SESSION_FILE
    if not path.exists():
        path.write_text(json.dumps({"prompts": [p.to_json() for p in prompts]}, indent=1) + "\n", encoding="utf-8")


def _remove_tree(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True)
