"""Building a voice profile from recordings of the enrollment prompts: check every take, adapt, install.

A take is used only when it passes every check, in this order, and the first that fails is its reason:

- **no speech**: the VAD (the same endpointer the console listens with) finds no speech in it;
- **too quiet**: the speech is below ``MIN_SPEECH_DBFS`` (a far microphone, a muted input);
- **clipped**: more than ``MAX_CLIPPED_FRACTION`` of the samples sit at full scale (the input gain is too high,
  and clipped speech teaches the model distorted sounds);
- **not the prompted sentence**: the base model, decoding the take against the prompts and other command
  sentences (``PromptChecker``), heard words that differ from the prompt by more than ``MAX_PROMPT_WER``.
  Measured with the whole command grammar on 30 prompts x 4 synthetic voices (clean and 20 dB): takes of the
  right sentence were at most 0.5 apart except a few short espeak prompts (rejected: read them again),
  takes of another prompt at least 0.75 apart.
  A take rejected only for this is **heard again** once the model has been adapted to the takes that passed:
  an accent the base model does not know is what enrollment is for, and the adapted model still decodes
  against every prompt and distractor, so another sentence is still heard as itself. Those it now hears as
  their prompt are used, and the model is adapted again with them (``heard_again`` in the metadata).

What adaptation learns from is the speech the decoder would hear (the VAD's frames with its noise floor),
and those samples are what the profile keeps as its recordings, so ``--add`` rebuilds from exactly them.
"""

from __future__ import annotations

import shutil
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from console.errors import UserError
from console.voice import profiles
from console.voice.enrollment_prompts import Prompt
from console.voice.noise_copies import DEFAULT_COPIES, NoiseCopy, with_copies

MIN_USABLE = 5
"""Fewest usable recordings a profile is built from (10 already give most of MLLR's gain: DESIGN.md 6)."""

MIN_SPEECH_DBFS = -40.0
MAX_CLIPPED_FRACTION = 0.001
CLIP_LEVEL = 32000
MAX_PROMPT_WER = 0.5
DISTRACTORS = 200
CHUNK = 480

DEFAULT_METHODS = ("mllr", "map")

DOUBTFUL_SUFFIX = ".doubtful.wav"
"""A training session's take of a prompt the base model did not hear (``<id>.doubtful.wav``): used when there
is no accepted ``<id>.wav``, and then only if the adapted model hears it as its prompt."""


class TooFewRecordings(UserError):
    """Fewer usable recordings than a profile needs; nothing was written."""


@dataclass
class Take:
    """One recording, checked: ``speech`` is what adaptation uses; ``reason`` why it was rejected."""

    id: str
    text: str
    speech: np.ndarray | None = None
    reason: str | None = None
    heard: str | None = None
    unheard: np.ndarray | None = None  # the speech of a take the base model did not hear as its prompt


@dataclass
class BuildReport:
    """What ``build_profile`` did (the ``--json`` of ``train NAME --from DIR``)."""

    profile: str
    used: int
    rejected: list[dict[str, str]]
    path: str
    seconds: float
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"profile": self.profile, "used": self.used, "rejected": self.rejected, "path": self.path,
                "seconds": self.seconds}


def speech_of(samples: np.ndarray) -> np.ndarray:
    """The samples the decoder would decode: the VAD's speech frames, with its noise floor."""
    from console.voice.recognizers.endpointing import SpeechFrame, UtteranceDetector

    detector = UtteranceDetector()
    frames = [e.samples for e in [*detector.accept(samples), *detector.flush()] if isinstance(e, SpeechFrame)]
    return np.concatenate(frames) if frames else np.zeros(0, dtype=np.int16)


def level_problem(samples: np.ndarray, speech: np.ndarray) -> str | None:
    """No speech, too quiet or clipped (the checks that need no decoder), or None."""
    from console.voice.audio import level_dbfs

    if speech.size == 0:
        return f"no speech (peak {level_dbfs(np.array([np.abs(samples).max(initial=0)])):.0f} dBFS)"
    level = level_dbfs(speech)
    if level < MIN_SPEECH_DBFS:
        return f"too quiet (speech at {level:.0f} dBFS, needs {MIN_SPEECH_DBFS:.0f} or louder: speak up or move closer)"
    clipped = float(np.mean(np.abs(samples.astype(np.int32)) >= CLIP_LEVEL)) if samples.size else 0.0
    if clipped > MAX_CLIPPED_FRACTION:
        return f"clipped ({100 * clipped:.1f} % of the samples at full scale: turn the input gain down)"
    return None


class PromptChecker:
    """Does a take say its prompt? The base model decodes it against the prompts plus other grammar sentences
    (``DISTRACTORS``); the words it hears are compared with the prompt.

    Not the whole command grammar: its coordinate sentences make the search slow (6-9 s for a 9 s prompt
    here), and a wrong take only has to lose to the sentence it really is or one near it.
    """

    def __init__(self, grammar: Any, prompts: Sequence[Prompt], model: str | None = None) -> None:
        import os
        import tempfile

        from console.voice.recognizers import pocketsphinx_backend as ps

        sentences = sorted({p.text for p in prompts} | {s for s, _ in grammar.examples(DISTRACTORS, seed=3)})
        alternatives = " | ".join(f"({s})" for s in sentences)
        with tempfile.TemporaryDirectory(prefix="armconsole-check-") as tmp:
            dictionary = os.path.join(tmp, "prompts.dict")
            ps.write_dictionary({w for s in sentences for w in s.split()}, dictionary)
            # Wide beams: with the console's, a 24-word prompt's only path was pruned and nothing came back.
            self._decoder = ps._decoder(model, bestpath=False, dict=dictionary, beam=1e-80, wbeam=1e-60, pbeam=1e-80)
        self._decoder.add_jsgf_string("prompts", f"#JSGF V1.0;\ngrammar prompts;\npublic <s> = {alternatives};\n")
        self._decoder.activate_search("prompts")
        self._ps = ps

    def heard(self, speech: np.ndarray) -> str:
        """What the decoder hears in ``speech`` (the VAD's frames), starting from the console's CMN prior."""
        decoder = self._decoder
        self._ps.forget_noise_estimate(decoder)
        decoder.set_cmn(self._ps.CMN_PRIOR)
        decoder.start_utt()
        data = np.asarray(speech, dtype=np.int16)
        for start in range(0, data.size, CHUNK):  # in pieces, as live: a whole utterance would get a batch CMN
            decoder.process_raw(data[start:start + CHUNK].tobytes())
        decoder.end_utt()
        hyp = decoder.hyp()
        return self._ps._normalize(hyp.hypstr) if hyp is not None else ""

    def problem(self, prompt: str, speech: np.ndarray) -> tuple[str | None, str]:
        from console.voice.recognizers.pocketsphinx_backend import word_error_rate

        heard = self.heard(speech)
        if word_error_rate(prompt, heard) > MAX_PROMPT_WER:
            return f"not the prompted sentence (heard {heard!r})" if heard else "not the prompted sentence", heard
        return None, heard


def check_take(prompt: Prompt, samples: np.ndarray, checker: PromptChecker) -> Take:
    speech = speech_of(samples)
    take = Take(prompt.id, prompt.text)
    take.reason = level_problem(samples, speech)
    if take.reason is None:
        take.reason, take.heard = checker.problem(prompt.text, speech)
        if take.reason is not None:
            take.unheard = speech  # heard again by the adapted model (``build_profile``)
    if take.reason is None:
        take.speech = speech
    return take


def read_takes(prompts: Sequence[Prompt], from_dir: Path, checker: PromptChecker) -> list[Take]:
    """Every prompt's recording in ``from_dir``, checked; a missing or unreadable file is a rejected take."""
    from console.voice.audio import read_wav

    takes = []
    for prompt in prompts:
        path = from_dir / f"{prompt.id}.wav"
        if not path.exists() and (from_dir / f"{prompt.id}{DOUBTFUL_SUFFIX}").exists():
            path = from_dir / f"{prompt.id}{DOUBTFUL_SUFFIX}"  # a training session's: heard again after adapting
        if not path.exists():
            takes.append(Take(prompt.id, prompt.text, reason=f"missing ({path.name} not in {from_dir})"))
            continue
        try:
            samples = read_wav(path)
        except UserError as err:
            takes.append(Take(prompt.id, prompt.text, reason=f"unreadable: {err}"))
            continue
        takes.append(check_take(prompt, samples, checker))
    return takes


def build_profile(name: str, from_dir: Path, prompts: Sequence[Prompt], grammar: Any, *, add: bool = False,
                  methods: Sequence[str] = DEFAULT_METHODS, root: Path | None = None,
                  noise: Sequence[NoiseCopy] = DEFAULT_COPIES,
                  progress: Callable[[Take], None] | None = None) -> BuildReport:
    """Check the takes, adapt the model, and install profile ``name`` (see the module docstring).

    ``add``: the existing profile's recordings are used too (a new take of the same id replaces the old).
    ``noise``: adaptation also learns from these noisy copies of every take (console/voice/noise_copies.py);
    the profile keeps only the takes themselves.
    Raises ``TooFewRecordings`` (nothing written) when fewer than ``MIN_USABLE`` takes are usable, and the
    adaptation module's errors when a tool is missing or fails; the old profile stays as it was either way.
    """
    from console.voice.audio import read_wav
    from console.voice.recognizers import sphinx_adaptation

    started = time.perf_counter()
    profiles.check_name(name)
    sphinx_adaptation.tool_paths(methods)  # say what to install before anyone waits for the checks
    checker = PromptChecker(grammar, prompts)
    takes = read_takes(prompts, Path(from_dir), checker)
    for take in takes:
        if progress is not None:
            progress(take)
    usable = {t.id: t for t in takes if t.speech is not None}
    previous: dict[str, Any] = {}
    if add:
        old_path = profiles.profile_dir(name, root)
        previous = profiles.read_metadata(old_path)
        for entry in previous.get("prompts", []):
            if entry["id"] not in usable:
                wav = old_path / profiles.RECORDINGS / f"{entry['id']}.wav"
                usable[entry["id"]] = Take(entry["id"], entry["text"], speech=read_wav(wav))
    kept = {entry["id"] for entry in previous.get("prompts", [])}
    rejected = [{"id": t.id, "reason": t.reason or ""} for t in takes
                if t.speech is None and not (t.id in kept and (t.reason or "").startswith("missing"))]
    if len(usable) < MIN_USABLE:
        raise TooFewRecordings(f"only {len(usable)} usable recording(s), a profile needs at least {MIN_USABLE}; "
                               "record the rejected prompts again" + _reasons(rejected))
    build = profiles.new_build_dir(name, root)
    try:
        result = _adapt(usable, build, methods, noise)
        adaptation_seconds = result.seconds
        recovered = _hear_again(takes, grammar, prompts, build, methods)
        if recovered:
            usable.update({t.id: t for t in recovered})
            result = _adapt(usable, build, methods, noise)
            adaptation_seconds += result.seconds
        for take in recovered:
            if progress is not None:
                progress(take)
        ordered = sorted(usable.values(), key=lambda t: t.id)
        heard_again = [t.id for t in recovered]
        now = datetime.now(timezone.utc).isoformat(timespec="seconds")
        profiles.write_metadata(build, {
            "name": name, "created": previous.get("created", now), "updated": now,
            "base_model": sphinx_adaptation.model_identity(), "adaptation": result.files,
            "checksums": profiles.adaptation_checksums(build, result.files),
            "prompts": [{"id": t.id, "text": t.text} for t in ordered],
            "noise_copies": [{"colour": c.colour, "snr_db": c.snr_db} for c in noise],
            "figures": {"recordings": len(ordered), "speech_seconds": round(sum(t.speech.size for t in ordered) / 16000, 2),
                        "frames": result.frames, "adaptation_seconds": round(adaptation_seconds, 3),
                        "heard_again": heard_again},
        })
        path = profiles.install(build, name, root)
    except BaseException:
        profiles.discard(build)
        raise
    rejected = [r for r in rejected if r["id"] not in heard_again]
    return BuildReport(name, len(usable), rejected, str(path), round(time.perf_counter() - started, 2),
                       {"frames": result.frames, "adaptation_seconds": round(adaptation_seconds, 3),
                        "heard_again": heard_again})


def _adapt(usable: dict[str, Take], build: Path, methods: Sequence[str], noise: Sequence[NoiseCopy]) -> Any:
    """Write the usable takes as the profile's recordings and adapt the model to them (and their noisy
    copies) in ``build``; the adaptation's result."""
    from console.voice.audio import write_wav
    from console.voice.recognizers import sphinx_adaptation
    from console.voice.recognizers.pocketsphinx_backend import CMN_PRIOR

    recordings = build / profiles.RECORDINGS
    shutil.rmtree(recordings, ignore_errors=True)
    recordings.mkdir()
    ordered = sorted(usable.values(), key=lambda t: t.id)
    for take in ordered:
        write_wav(recordings / f"{take.id}.wav", take.speech)
    utterances = _utterances(ordered, noise, sphinx_adaptation.Utterance)
    result = sphinx_adaptation.adapt(utterances, build, build / ".work", methods=methods, cmn_prior=CMN_PRIOR)
    shutil.rmtree(build / ".work", ignore_errors=True)
    return result


def _hear_again(takes: Sequence[Take], grammar: Any, prompts: Sequence[Prompt], build: Path,
                methods: Sequence[str]) -> list[Take]:
    """The takes the base model did not hear as their prompt that the model just adapted to this speaker
    does: an accent the base model does not know is what enrollment is for (module docstring)."""
    from console.voice.recognizers import sphinx_adaptation

    doubtful = [t for t in takes if t.unheard is not None]
    if not doubtful or "map" not in methods:
        return []
    checker = PromptChecker(grammar, prompts, model=str(build / sphinx_adaptation.MAP_DIR))
    recovered = []
    for take in doubtful:
        reason, heard = checker.problem(take.text, take.unheard)
        if reason is None:
            take.speech, take.reason, take.heard, take.unheard = take.unheard, None, heard, None
            recovered.append(take)
    return recovered


def _utterances(takes: Sequence[Take], noise: Sequence[NoiseCopy], utterance: Callable[..., Any]) -> list[Any]:
    """Every take, then its noisy copies (ids ``p01-brown15db``...), as the adaptation's utterances."""
    out = [utterance(t.id, t.text, t.speech) for t in takes]
    for take in takes:
        seed = zlib.crc32(take.id.encode())
        out += [utterance(f"{take.id}-{suffix}", take.text, samples)
                for suffix, samples in with_copies(take.speech, noise, seed)]
    return out


def _reasons(rejected: list[dict[str, str]]) -> str:
    return "".join(f"\n  {r['id']}: {r['reason']}" for r in rejected)


