#!/usr/bin/env python3
"""Enrollment and Whisper figures (issue 12, section 3): ``voice_benchmark.py --enroll``.

For every voice: enroll a profile from the default prompts spoken by that voice (the console's own
``enrollment.build_profile``: checks, sphinxtrain adaptation), then decode that voice's test commands (grammar
sentences that are not prompts), clean and at 20 dB SNR, its out-of-grammar sentences and stop phrases, and
the noise clips, three ways on the same clips: pocketsphinx without the profile, with it, and Whisper tiny.en
(``whisper_recognizer.py``; skipped, with the pip command, when the ``bench`` extra is not installed).

Clips, noise, decoding and scoring are voice_benchmark's; every result goes through the console's interpreter
(stop words in any result) and the recognizer's own accept/reject verdict, so the figures are what the arm
would do. The voices are the benchmark's five plus espeak-ng accents the tuning never used.

Run it nice'd, in the venv that has the ``bench`` extra (docs/voice.md, "Figures: enrollment and Whisper"):
``nice python benchmarks/voice_benchmark.py --enroll --jobs 2``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks import voice_benchmark as vb  # noqa: E402
from benchmarks.whisper_recognizer import INSTALL, model_dir  # noqa: E402
from tests.fixtures.audio import ClipMaker  # noqa: E402

NEW_VOICES = ("espeak:en-gb-scotland", "espeak:en-029")
"""espeak-ng accents no tuning or test used (Scottish, Caribbean): the figure is not tuned to them."""
VOICES = vb.VOICES + NEW_VOICES
CONDITIONS = ("clean", "20dB")
BASE, PROFILE, WHISPER = "pocketsphinx", "pocketsphinx + profile", "whisper tiny.en"
MLLR, MAP_MLLR = "pocketsphinx + MLLR transform", "pocketsphinx + MAP + MLLR"
CLEAN_PROFILE = "pocketsphinx + profile of clean takes only"
COLUMNS = (BASE, PROFILE, CLEAN_PROFILE, MLLR, MAP_MLLR, WHISPER)
COLUMN_NAMES = {"base": BASE, "profile": PROFILE, "clean-profile": CLEAN_PROFILE, "mllr": MLLR,
                "map-mllr": MAP_MLLR, "whisper": WHISPER}
DEFAULT_COLUMNS = ("base", "profile", "whisper")
PER_VOICE = (PROFILE, CLEAN_PROFILE, MLLR, MAP_MLLR)
"""Columns whose recognizer is built for each voice. A profile loads its MAP model
(``ResolvedProfile.decoder_options``); the other two load the same profile's MLLR transform on the base model
instead, or on the MAP model: the A/B that choice rests on. The clean-takes profile is built from the same
takes without the noisy copies adaptation also learns from (console/voice/noise_copies.py): that A/B."""

GOALS = {
    "clean": "profile: >= 97 % right, <= 1 % wrong motions, <= 1 % false stops",
    "20dB": "profile: >= 90 % right",
    "oog": "false accepts <= 2 %",
    "base": "without profile: no worse than before, wrong motions <= 1 %",
    "adaptation": "<= 60 s for 30 prompts",
    "startup": "<= 0.3 s added by a profile",
    "latency": "end of speech -> intent p95 <= 400 ms (quiet machine)",
}


def profile_name(voice: str, clean: bool = False) -> str:
    return voice.replace(":", "-") + ("-clean" if clean else "")


def profiles_root() -> Path:
    return vb.cache_dir().parent / "bench-profiles"


# -- enrollment (one voice per worker) ---------------------------------------------------------------------

def enroll(voice: str) -> dict:
    """Speak the default prompts with ``voice`` and build its profile exactly as ``armconsole train`` does."""
    from console.voice import enrollment, grammar as grammar_module
    from console.voice.enrollment_prompts import choose_prompts

    g = grammar_module.load_grammar()
    prompts = choose_prompts(g)
    maker = ClipMaker(vb.cache_dir())
    takes = profiles_root() / ".takes" / profile_name(voice)
    shutil.rmtree(takes, ignore_errors=True)
    takes.mkdir(parents=True)
    for prompt in prompts:
        shutil.copy(maker.clean(prompt.text, voice, 1.0), takes / f"{prompt.id}.wav")
    report = enrollment.build_profile(profile_name(voice), takes, prompts, g, root=profiles_root())
    enrollment.build_profile(profile_name(voice, clean=True), takes, prompts, g, root=profiles_root(), noise=())
    return {"voice": voice, "used": report.used, "prompts": len(prompts), "rejected": report.rejected,
            "seconds": report.seconds, "adaptation_seconds": report.details["adaptation_seconds"]}


STARTUP_REPEATS = 5
"""Start-ups per voice and kind: one start-up of the base recognizer varied 0.76-1.27 s CPU in one run, more
than the 0.3 s a profile may add, so a single pair measured the machine, not the profile (-0.28 to +0.42 s)."""


def startup_seconds(voice: str, repeats: int = STARTUP_REPEATS) -> dict[str, float]:
    """Recognizer start-up without and with ``voice``'s profile, wall and CPU seconds (the minimum of
    ``repeats``, alternating). CPU time is what a quiet machine would wait: the benchmark shares its cores."""
    from console.voice import grammar as grammar_module, recognizers

    g = grammar_module.load_grammar()
    recognizers.create("pocketsphinx", g)  # warm: imports and the model's files in the page cache
    times: dict[str, list[float]] = {"base": [], "profile": [], "base_cpu": [], "profile_cpu": []}
    for _ in range(repeats):
        for kind in ("base", "profile"):
            t0, c0 = time.perf_counter(), time.process_time()
            r = recognizers.create("pocketsphinx", g, profile=profile_name(voice) if kind == "profile" else None,
                                   profiles_root=str(profiles_root()))
            times[kind].append(time.perf_counter() - t0)
            times[kind + "_cpu"].append(time.process_time() - c0)
            if kind == "profile" and r.profile is None:
                raise RuntimeError(f"profile of {voice} not in use: {r.profile_problem}")
    return {kind: min(values) for kind, values in times.items()}


# -- decoding: (column, clip) tasks, each worker keeps the last recognizer it built ------------------------

def _recognizer(column: str, voice: str):
    from console.voice import grammar as grammar_module, recognizers

    g = vb._STATE.get("grammar") or grammar_module.load_grammar()
    vb._STATE["grammar"] = g
    if column == WHISPER:
        from benchmarks.whisper_recognizer import WhisperRecognizer

        return WhisperRecognizer(g)
    if column in (MLLR, MAP_MLLR):
        return _adapted_recognizer(g, voice, with_map=column == MAP_MLLR)
    profile = profile_name(voice, clean=column == CLEAN_PROFILE) if column in (PROFILE, CLEAN_PROFILE) else None
    recognizer = recognizers.create("pocketsphinx", g, profile=profile, profiles_root=str(profiles_root()))
    if profile and recognizer.profile != profile:
        raise RuntimeError(f"profile {profile} not in use: {recognizer.profile_problem}")
    return recognizer


def _adapted_recognizer(g, voice: str, with_map: bool):
    """pocketsphinx with ``voice``'s profile's MLLR transform (on its MAP model), checked like a profile."""
    from console.voice import profiles, recognizers
    from console.voice.recognizers.sphinx_adaptation import model_identity

    resolved = profiles.resolve(profile_name(voice), model_identity(), profiles_root())
    if resolved.mllr is None or (with_map and resolved.map_dir is None):
        raise RuntimeError(f"profile {resolved.name} has no MLLR transform (or no MAP model)")
    options = {"mllr": str(resolved.mllr), **({"hmm": str(resolved.map_dir)} if with_map else {})}
    return recognizers.create("pocketsphinx", g, decoder_options=options)


def decode_task(task: tuple[str, str, vb.Clip]) -> dict:
    """Decode one clip with the recognizer of ``column`` (for ``voice``'s profile), via voice_benchmark.decode."""
    column, voice, clip = task
    key = (column, voice if column in PER_VOICE else "")  # only the profile columns differ per voice
    if vb._STATE.get("key") != key:
        vb._STATE.pop("recognizer", None)
        before = vb.rss_mb()
        t0 = time.monotonic()
        vb._STATE["recognizer"] = _recognizer(column, voice)
        vb._STATE.update(key=key, load_s=time.monotonic() - t0, rss_model=vb.rss_mb() - before)
    return vb.decode(clip)


def decode_all(tasks: list, jobs: int) -> list[dict]:
    t0 = time.monotonic()
    outputs = []
    with ProcessPoolExecutor(jobs) as pool:
        for i, out in enumerate(pool.map(decode_task, tasks, chunksize=4), 1):
            outputs.append(out)
            if i % 100 == 0 or i == len(tasks):
                print(f"  decoded {i}/{len(tasks)} ({time.monotonic() - t0:.0f} s, load {os.getloadavg()[0]:.1f})",
                      flush=True)
    return outputs


# -- the run -----------------------------------------------------------------------------------------------

def corpus(args, grammar) -> tuple[dict[str, list[vb.Clip]], list[vb.Clip]]:
    """Per voice its clips (test commands that are no prompt, stops, out of grammar); the noise clips."""
    from console.voice.enrollment_prompts import choose_prompts

    prompted = {p.text for p in choose_prompts(grammar)}
    commands = [(t, i) for t, i in grammar.sentences_for_corpus(args.commands + len(prompted), seed=0)
                if t not in prompted][: args.commands]
    maker = ClipMaker(vb.cache_dir())
    per_voice = {voice: vb.command_clips(maker, voice, 1.0, commands, args.conditions)
                 + vb.stop_clips(maker, voice, [1.0]) + vb.oog_clips(maker, voice, args.oog, grammar)
                 for voice in args.voices}
    return per_voice, vb.noise_clips(maker, args.noise_seeds)


def tasks_for(column: str, per_voice, noise) -> list[tuple[str, str, vb.Clip]]:
    """Grouped by recognizer, so each worker builds each recognizer about once. The noise clips go through
    every voice's profile, and once through the recognizers that have none."""
    tasks = [(column, voice, clip) for voice, clips in per_voice.items() for clip in clips]
    noise_voices = list(per_voice) if column in PER_VOICE else ["-"]
    return tasks + [(column, voice, clip) for voice in noise_voices for clip in noise]


def enrollments(voices: list[str], jobs: int, reuse: bool) -> list[dict]:
    """Enroll every voice (in parallel); with ``reuse``, keep the profiles and figures of an earlier run."""
    import json

    record = profiles_root() / "enrollment.json"
    known = json.loads(record.read_text()) if reuse and record.exists() else {}
    todo = [v for v in voices if v not in known or not (profiles_root() / profile_name(v)).is_dir()]
    with ProcessPoolExecutor(jobs) as pool:
        for e in pool.map(enroll, todo):
            known[e["voice"]] = e
    record.write_text(json.dumps(known, indent=1))
    if reuse and len(todo) < len(voices):
        print(f"reused the profiles and enrollment figures of {len(voices) - len(todo)} voice(s) from {record}")
    return [known[v] for v in voices]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="voice_benchmark.py --enroll", description=__doc__.split("\n\n")[0])
    parser.add_argument("--voices", nargs="+", default=list(VOICES))
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS))
    parser.add_argument("--commands", type=int, default=40, help="test commands per voice (none is a prompt)")
    parser.add_argument("--oog", type=int, default=20, help="out-of-grammar sentences per voice")
    parser.add_argument("--noise-seeds", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--columns", nargs="+", choices=list(COLUMN_NAMES), default=list(DEFAULT_COLUMNS),
                        help="recognizers to measure (a column measured in another run: --report FILE FILE ...)")
    parser.add_argument("--reuse-profiles", action="store_true",
                        help="keep the profiles (and their enrollment figures) an earlier run built")
    parser.add_argument("--dump", metavar="FILE", default=str(vb.cache_dir().parent / "enroll-benchmark.pickle"),
                        help="pickle everything measured (default: %(default)s)")
    parser.add_argument("--report", metavar="FILE", nargs="+",
                        help="print the tables of --dump files again, decoding nothing (the columns of several "
                             "runs on the same clips together; the first file's enrollment and start-up figures)")
    parser.add_argument("--misses", action="store_true",
                        help="with --report: also list every clip that went wrong (wrong motions, false stops, "
                             "right commands refused) with what both decoders heard")
    args = parser.parse_args(argv)
    if args.report:
        return report_dump(args.report, misses=args.misses)

    from console.voice import grammar as grammar_module

    started = time.monotonic()
    loads = [os.getloadavg()[0]]
    g = grammar_module.load_grammar()
    per_voice, noise = corpus(args, g)
    print(f"corpus: {sum(map(len, per_voice.values()))} voice clips + {len(noise)} noise clips "
          f"({time.monotonic() - started:.0f} s)", flush=True)

    enrolled = enrollments(args.voices, args.jobs, args.reuse_profiles)
    for e in enrolled:
        print(f"enrolled {e['voice']}: {e['used']}/{e['prompts']} takes used, adaptation {e['adaptation_seconds']:.1f} s,"
              f" whole build {e['seconds']:.1f} s" + "".join(f"\n  rejected {r['id']}: {r['reason']}" for r in e["rejected"]),
              flush=True)
    startup = {voice: startup_seconds(voice) for voice in args.voices} if "profile" in args.columns else {}
    loads.append(os.getloadavg()[0])

    columns = [COLUMN_NAMES[c] for c in args.columns]
    if WHISPER in columns and model_dir() is None:
        print(f"whisper: not installed, column skipped; to measure it: {INSTALL}")
        columns.remove(WHISPER)
    results: dict[str, tuple[list, list]] = {}
    for column in columns:
        tasks = tasks_for(column, per_voice, noise)
        print(f"{column}: {len(tasks)} clips", flush=True)
        results[column] = ([t[1:] for t in tasks], decode_all(tasks, args.jobs))
        loads.append(os.getloadavg()[0])
        save(args.dump, {"args": args, "enrolled": enrolled, "startup": startup, "results": results,
                         "loads": loads, "elapsed": time.monotonic() - started})  # a column at a time
    print(f"raw results in {args.dump} (--report FILE prints the tables again)")
    from benchmarks.voice_enroll_report import print_report

    print_report(g, args, enrolled, startup, results, loads, time.monotonic() - started)
    return 0


def save(path: str, measured: dict) -> None:
    import pickle

    with open(path + ".tmp", "wb") as out:
        pickle.dump(measured, out)
    os.replace(path + ".tmp", path)


def report_dump(paths: list[str], misses: bool = False) -> int:
    import pickle

    from benchmarks.voice_enroll_report import print_misses, print_report
    from console.voice import grammar as grammar_module

    dumps = []
    for path in paths:
        with open(path, "rb") as dump:
            dumps.append(pickle.load(dump))
    first = dumps[0]
    results = {column: r for d in dumps for column, r in d["results"].items()}
    startup = next((d["startup"] for d in dumps if d["startup"]), {})
    print_report(grammar_module.load_grammar(), first["args"], first["enrolled"], startup, results,
                 [x for d in dumps for x in d["loads"]], max(d["elapsed"] for d in dumps))
    if misses:
        print_misses(grammar_module.load_grammar(), results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
