"""Speaker adaptation of pocketsphinx's acoustic model with CMU's own tools (Debian ``sphinxtrain``).

The wheel's US English model fits the voices it was trained on; a speaker it does not know gets rejections.
Adaptation moves the model toward one speaker from a few dozen sentences: ``bw`` collects statistics of how
the recordings align with the model's states, then ``mllr_solve`` turns them into one linear transform of
all means (MLLR: a 5 kB file, ``Decoder(mllr=...)``) and ``map_adapt`` into new means, variances, mixture
weights and transitions (MAP: a model directory used as ``hmm``). The facts and pitfalls were measured here
(DESIGN.md section 6, "Speaker adaptation"), and each one is a step below:

- the features must be exactly the decoder's: ``sphinx_fe`` gets the feature parameters on its command line
  (it silently ignores ``-argfile feat.params``), and the decoder's cepstral-mean prior (``CMN_PRIOR``) is
  subtracted from them, with ``bw -cmn none``, because that is what the decoder does with every utterance;
- the audio is what the decoder hears: the VAD's speech frames with the decoder's noise floor;
- the wheel has ``sendump`` (quantised mixture weights) where ``bw`` needs ``mixture_weights`` (converted
  here in numpy) and a binary ``mdef`` where it needs the text one (``pocketsphinx_mdef_convert``);
- ``bw`` skips an utterance with an unknown word with a warning and exits 0: its frame count is checked.

The tools are system packages, not Python ones: when one is missing, ``ToolMissing`` names the package.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import struct
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from console.errors import UserError
from console.voice.profiles import MAP_DIR, MLLR_FILE

SPHINXTRAIN_DIR = Path("/usr/lib/sphinxtrain")

TOOLS: dict[str, tuple[str, str]] = {
    "sphinx_fe": ("sphinx_fe", "sphinxbase-utils"),
    "pocketsphinx_mdef_convert": ("pocketsphinx_mdef_convert", "pocketsphinx"),
    "bw": (str(SPHINXTRAIN_DIR / "bw"), "sphinxtrain"),
    "mllr_solve": (str(SPHINXTRAIN_DIR / "mllr_solve"), "sphinxtrain"),
    "map_adapt": (str(SPHINXTRAIN_DIR / "map_adapt"), "sphinxtrain"),
    "mk_s2sendump": (str(SPHINXTRAIN_DIR / "mk_s2sendump"), "sphinxtrain"),
}
"""Tool -> (program, the Debian package that installs it)."""

FE_ARGS = ["-lowerf", "130", "-upperf", "6800", "-nfilt", "25", "-transform", "dct", "-lifter", "22",
           "-ncep", "13", "-nfft", "512", "-wlen", "0.025625", "-alpha", "0.97", "-dither", "no",
           "-remove_noise", "yes", "-remove_silence", "no", "-samprate", "16000"]
"""The wheel model's front end (its feat.params plus pocketsphinx's defaults), spelled out: see above."""

BW_ARGS = ["-ts2cbfn", ".ptm.", "-feat", "1s_c_d_dd", "-svspec", "0-12/13-25/26-38", "-cmn", "none",
           "-agc", "none", "-varnorm", "no", "-timing", "no"]

METHODS = ("mllr", "map")


class ToolMissing(UserError):
    """A CMU tool adaptation needs is not installed; the message names the Debian package."""


class AdaptationFailed(UserError):
    """A tool ran but produced nothing usable (its last lines are in the message)."""


@dataclass(frozen=True)
class Utterance:
    """One enrollment recording: its id, the words said, and the samples the decoder would hear."""

    id: str
    text: str
    samples: np.ndarray


@dataclass
class AdaptationResult:
    """What adaptation wrote into the output directory, and what it cost."""

    methods: list[str]
    frames: int
    seconds: float
    files: list[str] = field(default_factory=list)


def tool_paths(methods: Sequence[str] = METHODS) -> dict[str, str]:
    """Every tool ``methods`` need, found on this machine, or ``ToolMissing`` naming what to install."""
    needed = ["sphinx_fe", "pocketsphinx_mdef_convert", "bw"]
    needed += ["mllr_solve"] if "mllr" in methods else []
    needed += ["map_adapt", "mk_s2sendump"] if "map" in methods else []
    found: dict[str, str] = {}
    absent: list[tuple[str, str]] = []
    for name in needed:
        program, package = TOOLS[name]
        path = shutil.which(program)
        if path is None:
            absent.append((name, package))
        else:
            found[name] = path
    if absent:
        packages = sorted({package for _, package in absent})
        raise ToolMissing(
            "training a voice needs CMU's adaptation tools, missing here: "
            + ", ".join(f"{name} (Debian package {package})" for name, package in absent)
            + f"; install them with `sudo apt install {' '.join(packages)}` (the rest of the console works "
            "without them)")
    return found


def base_model_dir() -> Path:
    """The wheel's US English acoustic model, the one every profile adapts."""
    from pocketsphinx import get_model_path

    return Path(get_model_path("en-us/en-us"))


def model_identity(model_dir: Path | None = None) -> str:
    """A short fingerprint of an acoustic model's parameters: a profile is only valid for its own base model."""
    model_dir = Path(model_dir or base_model_dir())
    digest = hashlib.sha256()
    for name in ("mdef", "means", "variances", "sendump", "transition_matrices"):
        path = model_dir / name
        if path.exists():
            digest.update(name.encode())
            digest.update(path.read_bytes())
    return "sha256:" + digest.hexdigest()[:16]


def adapt(utterances: Sequence[Utterance], out_dir: Path, work_dir: Path, *,
          methods: Sequence[str] = METHODS, cmn_prior: str | None = None,
          dictionary: dict[str, list[str]] | None = None) -> AdaptationResult:
    """Adapt the base model to ``utterances``; write ``mllr_matrix`` and/or ``map/`` into ``out_dir``."""
    started = time.perf_counter()
    tools = tool_paths(methods)
    model = base_model_dir()
    work_dir.mkdir(parents=True, exist_ok=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    text_mdef = work_dir / "mdef.txt"
    _run([tools["pocketsphinx_mdef_convert"], "-text", str(model / "mdef"), str(text_mdef)])
    mixw = work_dir / "mixture_weights"
    sendump_to_mixture_weights(model / "sendump", mixw)
    _features(utterances, work_dir, tools["sphinx_fe"], cmn_prior)
    _transcripts(utterances, work_dir, dictionary)
    accum = work_dir / "accum"
    accum.mkdir(exist_ok=True)
    log = _run([tools["bw"], "-moddeffn", str(text_mdef), "-mixwfn", str(mixw), "-meanfn", str(model / "means"),
                "-varfn", str(model / "variances"), "-tmatfn", str(model / "transition_matrices"),
                "-dictfn", str(work_dir / "words.dict"), "-fdictfn", str(model / "noisedict"),
                "-ctlfn", str(work_dir / "ids.ctl"), "-lsnfn", str(work_dir / "words.transcription"),
                "-cepdir", str(work_dir / "features"), "-accumdir", str(accum), *BW_ARGS])
    frames = _bw_frames(log)
    if frames <= 0:
        raise AdaptationFailed("bw aligned no frame of the recordings (a word missing from the dictionary, or "
                               "no speech): " + _tail(log))
    files: list[str] = []
    if "mllr" in methods:
        _run([tools["mllr_solve"], "-meanfn", str(model / "means"), "-varfn", str(model / "variances"),
              "-outmllrfn", str(out_dir / MLLR_FILE), "-accumdir", str(accum)])
        files.append(MLLR_FILE)
    if "map" in methods:
        _map(tools, model, text_mdef, mixw, accum, work_dir, out_dir / MAP_DIR)
        files.append(MAP_DIR)
    return AdaptationResult(list(methods), frames, round(time.perf_counter() - started, 3), files)


def _map(tools: dict[str, str], model: Path, text_mdef: Path, mixw: Path, accum: Path, work_dir: Path,
         target: Path) -> None:
    """MAP-adapted parameters, as a model directory pocketsphinx loads as ``hmm``."""
    target.mkdir(parents=True, exist_ok=True)
    adapted_mixw = work_dir / "map_mixture_weights"
    _run([tools["map_adapt"], "-moddeffn", str(text_mdef), "-ts2cbfn", ".ptm.", "-meanfn", str(model / "means"),
          "-varfn", str(model / "variances"), "-mixwfn", str(mixw), "-tmatfn", str(model / "transition_matrices"),
          "-accumdir", str(accum), "-mapmeanfn", str(target / "means"), "-mapvarfn", str(target / "variances"),
          "-mapmixwfn", str(adapted_mixw), "-maptmatfn", str(target / "transition_matrices")])
    _run([tools["mk_s2sendump"], "-pocketsphinx", "yes", "-moddeffn", str(text_mdef), "-mixwfn", str(adapted_mixw),
          "-sendumpfn", str(target / "sendump")])
    for name in ("mdef", "feat.params", "noisedict"):
        shutil.copyfile(model / name, target / name)


# --------------------------------------------------------------------------- file formats

def read_sendump(path: Path) -> np.ndarray:
    """The wheel's quantised mixture weights -> float32 (senones, 3 streams, 128 codewords), rows summing to 1.

    Layout: int32-length strings up to an empty one, then int32 rows (codewords) and int32 cols (senones),
    then streams x rows x cols bytes q, with weight = 1.0001 ** -(q * 1024) (DESIGN.md section 6).
    """
    data = Path(path).read_bytes()
    offset = 0
    while True:
        (length,) = struct.unpack_from("<i", data, offset)
        offset += 4
        if length == 0:
            break
        offset += length
    rows, cols = struct.unpack_from("<ii", data, offset)
    offset += 8
    streams = (len(data) - offset) // (rows * cols)
    q = np.frombuffer(data, dtype=np.uint8, count=streams * rows * cols, offset=offset)
    weights = np.power(1.0001, -(q.astype(np.float64) * 1024)).reshape(streams, rows, cols)
    weights = weights.transpose(2, 0, 1)
    weights /= weights.sum(axis=2, keepdims=True)
    return weights.astype(np.float32)


def sendump_to_mixture_weights(sendump: Path, out: Path) -> Path:
    """Write the s3 ``mixture_weights`` file bw reads, from the wheel's ``sendump``."""
    weights = read_sendump(sendump)
    senones, streams, codewords = weights.shape
    header = b"s3\nversion 1.0\nendhdr\n"  # no chksum0 line: its mere presence means a checksum follows
    with open(out, "wb") as f:
        f.write(header)
        f.write(struct.pack("<I", 0x11223344))
        f.write(struct.pack("<iiii", senones, streams, codewords, weights.size))
        f.write(weights.astype("<f4").tobytes())
    return out


def read_mfc(path: Path) -> np.ndarray:
    """A Sphinx feature file: int32 count of floats, then float32 frames x 13 (byte order detected)."""
    data = Path(path).read_bytes()
    for order in ("<", ">"):
        (count,) = struct.unpack_from(order + "i", data, 0)
        if count * 4 + 4 == len(data):
            return np.frombuffer(data, dtype=order + "f4", offset=4).reshape(-1, 13).astype(np.float32)
    raise AdaptationFailed(f"{path}: not a Sphinx feature file")


def write_mfc(path: Path, cepstra: np.ndarray) -> None:
    values = np.ascontiguousarray(cepstra, dtype="<f4")
    Path(path).write_bytes(struct.pack("<i", values.size) + values.tobytes())


def _features(utterances: Sequence[Utterance], work_dir: Path, sphinx_fe: str, cmn_prior: str | None) -> None:
    """The decoder's cepstra of every utterance, with its cepstral-mean prior already taken off."""
    from console.voice.audio import write_wav

    audio, features = work_dir / "audio", work_dir / "features"
    audio.mkdir(exist_ok=True)
    features.mkdir(exist_ok=True)
    for utterance in utterances:
        write_wav(audio / f"{utterance.id}.wav", utterance.samples)
    ctl = work_dir / "ids.ctl"
    ctl.write_text("".join(f"{u.id}\n" for u in utterances), encoding="utf-8")
    _run([sphinx_fe, "-c", str(ctl), "-di", str(audio), "-do", str(features), "-ei", "wav", "-eo", "mfc",
          "-mswav", "yes", *FE_ARGS])
    prior = np.array([float(v) for v in cmn_prior.split(",")], dtype=np.float32) if cmn_prior else None
    for utterance in utterances:
        path = features / f"{utterance.id}.mfc"
        cepstra = read_mfc(path)
        write_mfc(path, cepstra - prior if prior is not None else cepstra - cepstra.mean(axis=0))


def _transcripts(utterances: Sequence[Utterance], work_dir: Path,
                 dictionary: dict[str, list[str]] | None) -> None:
    """bw's transcript (``<s> words </s> (id)``) and a dictionary of just the words said."""
    if dictionary is None:
        from console.voice.recognizers.pocketsphinx_backend import pronunciations

        dictionary = pronunciations()
    words = sorted({w for u in utterances for w in u.text.split()})
    unknown = [w for w in words if w not in dictionary]
    if unknown:
        raise AdaptationFailed("no pronunciation for: " + ", ".join(unknown))
    with open(work_dir / "words.dict", "w", encoding="utf-8") as out:
        for word in words:
            for line in dictionary[word]:
                out.write(line + "\n")
    (work_dir / "words.transcription").write_text(
        "".join(f"<s> {u.text} </s> ({u.id})\n" for u in utterances), encoding="utf-8")


def _run(command: list[str]) -> str:
    result = subprocess.run(command, capture_output=True, text=True, errors="replace")
    log = result.stdout + result.stderr
    if result.returncode != 0:
        raise AdaptationFailed(f"{Path(command[0]).name} failed (exit {result.returncode}): {_tail(log)}")
    return log


def _bw_frames(log: str) -> int:
    """The frames bw aligned ("overall> stats N (-0.1234) ..."); 0 when it skipped every utterance."""
    match = re.search(r"overall>\s+stats\s+(\d+)", log)
    return int(match.group(1)) if match else 0


def _tail(log: str, lines: int = 4) -> str:
    return " | ".join(line.strip() for line in log.strip().splitlines()[-lines:]) or "(no output)"
