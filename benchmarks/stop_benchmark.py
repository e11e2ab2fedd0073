#!/usr/bin/env python3
"""Stop-word benchmark: is the stop heard when said, and only then? Figures per voice, not a test.

For every voice (the voice benchmark's own, plus espeak-ng accents the tuning never used) it decodes, through
the real recognizer and the console's one interpreter, command clips that say no stop and clips that say a
stop word, without a voice profile and with one enrolled on that voice (the 30 default prompts), and prints:

- **false stops**: command clips that produced a stop or emergency stop, from a partial or an accepted final;
- **heard stops**: stop clips that produced one;
- **latency**: from the true end of the stop word to the partial that stopped (p50, p95; goal p95 < 250 ms);
- a **confusion table**: which stop word (as the recognizer heard it) came out of which command sentence.

Run it nice'd: ``nice python benchmarks/stop_benchmark.py --jobs 2`` (about 10 minutes for 8 voices).
``--no-profile`` skips enrollment (it needs the sphinxtrain tools); ``--snr 20`` adds pink noise.
Clips are cached with the voice benchmark's corpus (never in git); profiles are built in a temporary folder.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.stats import percentile  # noqa: E402
from benchmarks.voice_benchmark import VOICES, ClipMaker, cache_dir, read_clip, true_speech_end  # noqa: E402

NEW_VOICES = ("espeak:en-gb-scotland", "espeak:en-029")
"""Accents no threshold or synonym was chosen on: the figure must hold for a speaker nobody tuned to."""

CONFUSABLE = (
    "open the gripper", "close the gripper", "turn left thirty degrees", "faster", "slower", "hold it",
    "hold the object", "hold", "hold on to it", "grab it", "drop it", "go home", "park", "help", "status",
    "what is your status", "shoulder up", "wrist down", "pick", "place it", "nod yes", "dance", "wave hello",
    "resume", "continue", "keep going", "carry on", "go on", "half speed", "full speed", "save pose two",
    "start recording sequence one", "finish the recording", "stop listening", "cancel", "undo that",
    "let go", "release it", "open the claw", "turn the base left thirty degrees", "what is the time",
    "play sequence one until stopped", "elbow up ten degrees", "move forward five centimeters",
)
"""Commands worth checking by hand: the sentences that came out as stops in issue 12 and in earlier runs,
plus every short command (a short utterance gives a stop word the most room). Those that the grammar does
not parse, or that mean stop themselves, are skipped."""

STOP_FORMS = ("{w}", "{w} {w}", "please {w}")
"""How each stop word is said in the stop clips (alone, twice, inside a phrase)."""


@dataclass
class Clip:
    path: str
    text: str
    says_stop: bool
    speech_end: float


@dataclass
class Figures:
    commands: int = 0
    false_stops: list[tuple[str, str]] = field(default_factory=list)  # (command said, text that stopped)
    stops: int = 0
    heard: int = 0
    missed: list[str] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)


def stop_words(grammar) -> list[str]:
    return [w for words in grammar.stop_words.values() for w in words]


def command_texts(grammar, n: int, exclude: set[str]) -> list[str]:
    """The commands that say no stop: the confusable list and ``n`` corpus sentences, none an enrollment prompt."""
    from console.voice import intents

    texts = list(CONFUSABLE) + [text for text, _ in grammar.sentences_for_corpus(n, seed=1)]
    kept = []
    for text in dict.fromkeys(texts):
        parsed = intents.parse(text, grammar)
        if (text in exclude or not isinstance(parsed, intents.Intent) or parsed.name in ("stop", "emergency_stop")
                or intents.stop_word(text, grammar) is not None):
            continue
        kept.append(text)
    return kept


def stop_texts(grammar) -> list[str]:
    return [form.format(w=word) for word in stop_words(grammar) for form in STOP_FORMS]


def make_clips(maker: ClipMaker, voice: str, commands: list[str], stops: list[str], snr: float | None) -> list[Clip]:
    clips = []
    for text, says in [(t, False) for t in commands] + [(t, True) for t in stops]:
        end = true_speech_end(read_clip(maker.clean(text, voice)))
        path = maker.clip(text, voice, 1.0, snr, seed=hash((text, voice)) % 1000)
        clips.append(Clip(str(path), text, says, end))
    return clips


# -- decoding (one worker process per voice and profile) ----------------------------------------------------

def decode_all(voice: str, clips: list[Clip], profile: str | None, root: str | None,
               stop_hold: float | None = None) -> list[dict]:
    """Per clip: the text whose result first called for a stop (None: no stop), that stop's latency, and the
    trace (per 30 ms block: audio time, grammar and n-gram hypotheses) that ``--dump`` keeps for analysis."""
    from console.voice import grammar as grammar_module
    from console.voice import recognizers
    from console.voice.audio import read_wav
    from console.voice.interpreter import STOP_INTENTS, Interpreter

    grammar = grammar_module.load_grammar()
    # No phone loop: it only decides whether a final is accepted, and a stop acts from the words either way.
    options: dict = {"max_phone_gap": None, **({"profiles_root": root} if profile else {})}
    if stop_hold is not None:
        options["stop_hold"] = stop_hold
    recognizer = recognizers.create("pocketsphinx", grammar, profile=profile, **options)
    if profile and recognizer.profile != profile:
        raise SystemExit(f"{voice}: profile not used: {recognizer.profile_problem}")
    out = []
    for clip in clips:
        recognizer.reset()
        interpreter = Interpreter(grammar)
        samples = read_wav(clip.path)
        stopped, latency, trace = None, None, []
        for start in range(0, samples.size + 480, 480):
            t0 = time.process_time()  # CPU time: on this shared machine wall time mostly measures the others' load
            results = recognizer.accept(samples[start:start + 480]) if start < samples.size else recognizer.flush()
            dt = time.process_time() - t0
            if recognizer.detector.in_speech or results:
                trace.append((min(start + 480, samples.size) / 16000, dt, recognizer._hyp_text("grammar"),
                              recognizer._hyp_text("ngram"),
                              [(r.kind, r.text, r.rejected, r.details.get("decoder")) for r in results]))
            for result in results:
                heard = interpreter.hear(result)
                is_stop = heard.stop is not None or (heard.intent is not None and heard.intent.name in STOP_INTENTS)
                if is_stop and stopped is None:
                    stopped = f"{result.kind}: {result.text}"
                    if heard.stop and result.kind == "partial":
                        latency = result.audio_time - clip.speech_end + dt
        out.append({"stopped": stopped, "latency": latency, "trace": trace})
    return out


def replay(decoded: dict, grammar, agree_hold: float, alone_hold: float, plain_hold: float,
           pause_hold: float | None = None, clip_path: str | None = None) -> dict:
    """The stop decision of a recorded trace again, through the recognizer's own ``StopGuard`` with other holds:
    decoding does not depend on the stop rule, so one decoding run scores every rule. Latency: audio time only.
    The speaker's silence for ``pause_hold`` is found again from the clip's audio, by the recognizer's own
    ``UtteranceDetector`` (it is deterministic, so older dumps can be scored with the pause rule too)."""
    from console.voice import intents
    from console.voice.recognizers.stop_guard import StopGuard, stop_command_test

    quiet = quiet_by_frame(clip_path) if pause_hold is not None and clip_path else {}
    guard = StopGuard(lambda text: intents.stop_word(text, grammar), agree_hold, alone_hold, plain_hold, pause_hold,
                      is_stop_command=stop_command_test(lambda text: intents.parse(text, grammar)),
                      whole_only={"ngram"})
    for audio_time, _, grammar_text, ngram_text, results in decoded["trace"]:
        final = any(kind == "final" for kind, *_ in results)
        texts = {"grammar": grammar_text, "ngram": ngram_text}
        source = guard.hear(texts, audio_time, final, quiet.get(frames_seen(audio_time), 0.0))
        if source is not None:
            return {"stopped": f"{'final' if final else 'partial'}: {texts[source]}", "latency": audio_time, "trace": []}
    # The interpreter also acts on a stop word in any final, accepted or not (the live run counts those too).
    finals = [text for *_, results in decoded["trace"] for kind, text, *_ in results if kind == "final" and text]
    said = next((text for text in finals if intents.stop_word(text, grammar)), None)
    return {"stopped": f"final: {said}" if said else None, "latency": None, "trace": []}


def quiet_by_frame(path: str) -> dict[int, float]:
    """Frames seen -> how long the speaker had been silent then, as the live recognizer's detector saw it."""
    from console.voice.audio import read_wav
    from console.voice.recognizers.endpointing import SpeechFrame, UtteranceDetector

    detector, quiet = UtteranceDetector(), {}
    samples = read_wav(path)
    for start in range(0, samples.size, 480):
        for event in detector.accept(samples[start:start + 480]):
            if isinstance(event, SpeechFrame):
                quiet[frames_seen(event.audio_time)] = event.quiet
    return quiet


def frames_seen(audio_time: float) -> int:
    """30 ms frames of audio up to ``audio_time``: the key that matches a trace's block to the detector's frame."""
    return round(audio_time * 16000 / 480)


def enroll(voice: str, maker: ClipMaker, grammar, root: Path) -> tuple[str, float]:
    """A profile for ``voice`` from the 30 default prompts spoken by it; returns its name and build time."""
    import shutil

    from console.voice import enrollment
    from console.voice.enrollment_prompts import choose_prompts

    name = voice.replace(":", "-").replace("+", "-")
    prompts = choose_prompts(grammar)
    takes = root / f"takes-{name}"
    takes.mkdir(parents=True, exist_ok=True)
    for prompt in prompts:
        shutil.copy(maker.clean(prompt.text, voice), takes / f"{prompt.id}.wav")
    report = enrollment.build_profile(name, takes, prompts, grammar, root=root / "voices")
    return name, report.seconds


def score(clips: list[Clip], decoded: list[dict]) -> Figures:
    figures = Figures()
    for clip, d in zip(clips, decoded):
        stopped, latency = d["stopped"], d["latency"]
        if clip.says_stop:
            figures.stops += 1
            if stopped is None:
                figures.missed.append(clip.text)
            else:
                figures.heard += 1
                if latency is not None:
                    figures.latencies.append(latency)
        else:
            figures.commands += 1
            if stopped is not None:
                figures.false_stops.append((clip.text, stopped))
    return figures


def pct(a: int, n: int) -> str:
    return f"{100 * a / n:5.1f}%" if n else "   - "


def confusion(grammar, rows: list[tuple[str, str, str]]) -> None:
    """Stop word as heard -> the command sentences it came out of, with counts (over all voices and runs)."""
    words = stop_words(grammar)
    table: dict[str, Counter] = {}
    for _, said, heard in rows:
        text = heard.split(": ", 1)[1]
        padded = f" {text} "
        word = next((w for w in words if f" {w} " in padded), text)
        table.setdefault(word, Counter())[said] += 1
    print("\n== confusion: stop word heard <- command said (count over voices and profile runs)")
    for word in words:
        counts = table.pop(word, Counter())
        print(f"  {word:10} {sum(counts.values()):3d}  " + ", ".join(f"{s!r} x{c}" for s, c in counts.most_common()))
    for word, counts in table.items():  # a final that parsed as a stop without a stop word
        print(f"  {word:10} {sum(counts.values()):3d}  " + ", ".join(f"{s!r} x{c}" for s, c in counts.most_common()))


def report(voice, profile, f, verbose: bool) -> list[tuple]:
    """Print a voice's row (and with ``verbose`` each false and missed stop); its confusion rows."""
    print_row(voice, profile, f)
    if verbose:
        for said, heard in f.false_stops:
            print(f"    false stop: {said!r} -> {heard!r}")
        for said in f.missed:
            print(f"    missed stop: {said!r}")
    return [(voice, said, heard) for said, heard in f.false_stops]


def print_row(voice: str, profile: str | None, f: Figures) -> None:
    print(f"{voice:24} {'yes' if profile else 'no':8} {len(f.false_stops):4d}/{f.commands:<4d}"
          f"{pct(len(f.false_stops), f.commands):>7} {f.heard:4d}/{f.stops:<4d}{pct(f.heard, f.stops):>7}"
          f" {1000 * percentile(f.latencies, .5):7.0f} {1000 * percentile(f.latencies, .95):7.0f}", flush=True)


HEADER = f"{'voice':24} {'profile':8} {'false stops':>16} {'heard stops':>16} {'p50 ms':>7} {'p95 ms':>7}"


def rescore(args, grammar) -> int:
    import pickle

    from console.voice import intents
    from console.voice.recognizers.pocketsphinx_backend import (PLAIN_STOP_HOLD_S, STOP_AFTER_PAUSE_S,
                                                                 STOP_HOLD_ALONE_S, STOP_HOLD_S)

    agree = STOP_HOLD_S if args.stop_hold is None else args.stop_hold
    alone = STOP_HOLD_ALONE_S if args.stop_hold_alone is None else args.stop_hold_alone
    pause = STOP_AFTER_PAUSE_S if args.stop_after_pause is None else (args.stop_after_pause or None)
    plain = PLAIN_STOP_HOLD_S if args.plain_stop_hold is None else args.plain_stop_hold
    with open(args.rescore, "rb") as dump:
        runs = pickle.load(dump)
    print(f"rescored {args.rescore}: stop_hold {agree} s (plain stop {plain} s), stop_hold_alone {alone} s "
          "(latency: audio time only)")
    print(HEADER)
    rows, latencies = [], []
    for voice, profile, clips, decoded in runs:
        again = []
        for clip in clips:  # what a clip says is judged by the stop words scored with
            clip.says_stop = intents.stop_word(clip.text, grammar) is not None
        kept = [i for i, c in enumerate(clips)  # a stop clip of a dropped synonym is neither stop nor command
                if c.says_stop or isinstance(intents.parse(c.text, grammar), intents.Intent)]
        clips, decoded = [clips[i] for i in kept], [decoded[i] for i in kept]
        for clip, d in zip(clips, decoded):
            r = replay(d, grammar, agree, alone, plain, pause, clip.path)
            if r["latency"] is not None:
                r["latency"] = r["latency"] - clip.speech_end  # from a partial or the end of the utterance, as live
            again.append(r)
        f = score(clips, again)
        latencies += f.latencies
        rows += report(voice, profile, f, args.verbose)
    print(f"all: stop latency p50 {1000 * percentile(latencies, .5):.0f} ms, p95 {1000 * percentile(latencies, .95):.0f} ms "
          f"over {len(latencies)} stops heard (a partial or the end of the utterance)")
    confusion(grammar, rows)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--voices", nargs="+", default=list(VOICES) + list(NEW_VOICES))
    parser.add_argument("--commands", type=int, default=30, help="corpus commands per voice (plus the confusable list)")
    parser.add_argument("--snr", type=float, default=None, help="pink noise at this SNR (dB); clean without")
    parser.add_argument("--no-profile", action="store_true", help="only the base model (no enrollment)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--stop-hold", type=float, default=None, help="pocketsphinx stop_hold (s) to try")
    parser.add_argument("--plain-stop-hold", type=float, default=None, help="--rescore: the hold of a plain stop "
                        "(default: the recognizer's)")
    parser.add_argument("--stop-hold-alone", type=float, default=None, help="pocketsphinx stop_hold_alone (s)")
    parser.add_argument("--stop-after-pause", type=float, default=None,
                        help="--rescore: the silence after a whole stop sentence that lets it act (s; 0: never)")
    parser.add_argument("--rescore", metavar="FILE", help="score a --dump file again through StopGuard with the "
                        "holds given (default: the recognizer's), without decoding")
    parser.add_argument("--grammar", metavar="TOML", help="--rescore with this grammar's stop words instead (e.g. "
                        "an older commands.toml); --stop-hold 0 --plain-stop-hold 0 --stop-hold-alone 0 is the rule "
                        "before issue 12")
    parser.add_argument("--profiles-root", metavar="DIR", help="use the profiles DIR/<voice> already built (e.g. the "
                        "enrollment benchmark's ~/.cache/armconsole/bench-profiles) instead of enrolling again")
    parser.add_argument("--dump", metavar="FILE", help="pickle the clips and per-block traces, for analysis")
    parser.add_argument("--verbose", action="store_true", help="list every false stop and missed stop")
    args = parser.parse_args()

    from console.voice import grammar as grammar_module
    from console.voice.enrollment_prompts import choose_prompts

    grammar = grammar_module.load_grammar()
    if args.rescore:
        return rescore(args, grammar_module.load_grammar([args.grammar], builtin=False) if args.grammar else grammar)
    maker = ClipMaker(cache_dir())
    prompts = {p.text for p in choose_prompts(grammar)}
    commands, stops = command_texts(grammar, args.commands, prompts), stop_texts(grammar)
    print(f"stop words: {', '.join(stop_words(grammar))}; {len(commands)} command clips and {len(stops)} stop clips "
          f"per voice, {'clean' if args.snr is None else f'{args.snr:g} dB SNR'}", flush=True)
    t0 = time.monotonic()
    print(HEADER, flush=True)
    rows, all_latencies, dump = [], [], []
    with tempfile.TemporaryDirectory(prefix="stop-bench-") as tmp, ProcessPoolExecutor(args.jobs) as pool:
        root = Path(tmp)
        clips = {voice: make_clips(maker, voice, commands, stops, args.snr) for voice in args.voices}
        futures = {pool.submit(decode_all, v, clips[v], None, None, args.stop_hold): (v, None) for v in args.voices}
        if not args.no_profile:  # enroll while the base model decodes
            for voice in args.voices:
                if args.profiles_root:
                    from benchmarks.voice_enroll_benchmark import profile_name

                    name, voices_root = profile_name(voice), args.profiles_root
                else:
                    name, seconds = enroll(voice, maker, grammar, root)
                    voices_root = str(root / "voices")
                    print(f"{voice}: enrolled in {seconds:.1f} s", flush=True)
                futures[pool.submit(decode_all, voice, clips[voice], name, voices_root,
                                    args.stop_hold)] = (voice, name)
        for future in as_completed(futures):
            voice, profile = futures[future]
            decoded = future.result()
            dump.append((voice, profile, clips[voice], decoded))
            f = score(clips[voice], decoded)
            all_latencies += f.latencies
            rows += report(voice, profile, f, args.verbose)
            if args.dump:  # after every run, so an interrupted benchmark still leaves its figures
                import pickle

                with open(args.dump, "wb") as out:
                    pickle.dump(dump, out)
    print(f"decoded in {time.monotonic() - t0:.0f} s")
    print(f"all voices: stop latency p50 {1000 * percentile(all_latencies, .5):.0f} ms, "
          f"p95 {1000 * percentile(all_latencies, .95):.0f} ms over {len(all_latencies)} stops heard from partials")
    confusion(grammar, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
