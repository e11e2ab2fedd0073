"""The tables of ``voice_benchmark.py --enroll``, in Markdown (they go into docs/voice.md as printed), with the
issue's goals next to the figures and a plain verdict on each.

Scoring is voice_benchmark's ``score`` with the recognizer's own verdict (``Policy(verdict=True)``).
"""

from __future__ import annotations

import statistics
from typing import Any

from benchmarks import voice_benchmark as vb
from benchmarks.stats import percentile
from benchmarks.voice_enroll_benchmark import BASE, COLUMNS, GOALS, PROFILE, WHISPER

VERDICT = vb.Policy(verdict=True)


def pct(a: int, n: int) -> float:
    return 100.0 * a / n if n else float("nan")


def group(clip: vb.Clip) -> str:
    """One row per voice and condition, the voice's out-of-grammar clips, and the noise clips pooled."""
    if clip.kind == "command":
        return f"{clip.voice}|{clip.condition}"
    if clip.kind == "oog":
        return f"{clip.voice}|oog"
    return "noise"


def tables(g: Any, results: dict) -> dict[str, dict[str, vb.Score]]:
    """Column -> group ("voice|clean", "voice|20dB", "voice|oog", "noise", "all|clean", ...) -> Score."""
    out = {}
    for column, (tasks, outputs) in results.items():
        clips = [clip for _, clip in tasks]
        table = vb.score(clips, outputs, VERDICT, g, group=group)
        for condition in ("clean", "20dB", "oog"):
            total = vb.Score()
            for name, s in table.items():
                if name.endswith("|" + condition):
                    for attr in ("n", "correct", "wrong", "rejected", "wrong_motion", "read_back", "quiet", "false_stops"):
                        setattr(total, attr, getattr(total, attr) + getattr(s, attr))
                    total.latencies += s.latencies
                    total.latencies_cpu += s.latencies_cpu
            table[f"all|{condition}"] = total
        out[column] = table
    return out


def print_misses(g: Any, results: dict) -> None:
    """Every clip that went wrong, per column, as docs/voice.md discusses them: wrong motions, false stops, and
    right commands the recognizer refused (with its reason), each with what both decoders heard."""
    from console.voice import intents

    for column, (tasks, outputs) in results.items():
        print(f"\n## Misses: {column}\n")
        for (voice, clip), out in zip(tasks, outputs):
            if clip.kind == "stop":
                continue
            verdict = vb.judge(clip, out, VERDICT, g)
            refused = [f for f in out["finals"] if f["rejected"] is not None and clip.kind == "command"
                       and isinstance(parsed := intents.parse(f["text"], g), intents.Intent)
                       and vb.key_of(parsed) == clip.expected]
            what = [name for name, hit in (("wrong motion", verdict.wrong_motion), ("false stop", verdict.false_stop),
                                           ("right but refused", refused and verdict.outcome != "right")) if hit]
            if not what:
                continue
            heard = "; ".join(_heard(final) for final in out["finals"])
            print(f"- {', '.join(what)}: {voice} {clip.kind} {clip.condition}, said {clip.text!r}, heard {heard or 'nothing'}")


def _heard(final: dict) -> str:
    """One final as the misses list shows it: both decoders' words, the phone-loop gap, the refusal."""
    details, gap = final["details"], final["details"].get("phone_gap")
    fit = "" if gap is None else f", phone gap {gap:.2f}"  # vosk and Whisper have none
    refused = f", refused: {final['rejected']}" if final["rejected"] else ""
    return f"{final['text']!r} (second opinion {details.get('ngram_text')!r}{fit}{refused})"


def cell(s: vb.Score | None) -> str:
    if s is None or not s.n:
        return "-"
    return (f"{pct(s.correct, s.n):.1f} / {pct(s.wrong_motion, s.n):.1f} / {pct(s.false_stops, s.quiet):.1f} / "
            f"{pct(s.rejected, s.n):.1f}")


def print_report(g: Any, args: Any, enrolled: list[dict], startup: dict, results: dict, loads: list[float],
                 elapsed: float) -> None:
    t = tables(g, results)
    columns = [c for c in COLUMNS if c in t]
    print(f"\n## Commands: right % / wrong motions % / false stops % / rejected % "
          f"({args.commands} test commands per voice and condition, none of them a prompt)\n")
    print("| voice | condition | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for voice in [*args.voices, "all"]:
        for condition in args.conditions:
            key = f"{voice}|{condition}"
            name = "**all voices**" if voice == "all" else voice
            print(f"| {name} | {condition} | " + " | ".join(cell(t[c].get(key)) for c in columns) + " |")
    print("\n## Out-of-grammar speech and noise: false accepts % (false stops %), of n clips\n")
    print("| clips | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for key, label in (("all|oog", "out of grammar, all voices"), ("noise", "noise and silence")):
        print(f"| {label} | " + " | ".join(
            f"{pct(t[c][key].wrong, t[c][key].n):.1f} ({pct(t[c][key].false_stops, t[c][key].quiet):.1f}) of {t[c][key].n}"
            for c in columns) + " |")
    print("\nout-of-grammar false accepts by voice: " + "; ".join(
        f"{v} " + "/".join(f"{pct(t[c][f'{v}|oog'].wrong, t[c][f'{v}|oog'].n):.0f}" for c in columns)
        for v in args.voices) + f" % ({' / '.join(columns)})")
    print_stops(results, columns)
    print_timing(t, results, columns, enrolled, startup, loads, elapsed)
    print_goals(t, args, enrolled, startup, columns)


def print_stops(results: dict, columns: list[str]) -> None:
    print("\n## Stop phrases heard (a stop acted, from any result); latency after the word ends, from partials\n")
    for column in columns:
        tasks, outputs = results[column]
        stops = [o for (_, c), o in zip(tasks, outputs) if c.kind == "stop"]
        heard = [o for o in stops if o["stopped"]]
        partial = [o["stop_latency"] for o in stops if o["stop_latency"] is not None]
        lat = (f"p50 {1000 * percentile(partial, .5):.0f} ms, p95 {1000 * percentile(partial, .95):.0f} ms"
               if partial else "no partials")
        print(f"- {column}: {len(heard)}/{len(stops)} ({pct(len(heard), len(stops)):.1f} %); {lat}")


def print_timing(t: dict, results: dict, columns: list[str], enrolled: list[dict], startup: dict,
                 loads: list[float], elapsed: float) -> None:
    print("\n## Timing\n")
    adapt = [e["adaptation_seconds"] for e in enrolled]
    build = [e["seconds"] for e in enrolled]
    print(f"- enrollment of {enrolled[0]['prompts']} prompts: adaptation {min(adapt):.1f}-{max(adapt):.1f} s "
          f"(median {statistics.median(adapt):.1f}); the whole build with the take checks "
          f"{min(build):.1f}-{max(build):.1f} s; takes used: "
          + ", ".join(f"{e['voice']} {e['used']}" for e in enrolled))
    if not startup:
        return print_columns_timing(t, results, columns, loads, elapsed)
    added = [s["profile_cpu"] - s["base_cpu"] for s in startup.values()]
    wall = [s["profile"] - s["base"] for s in startup.values()]
    print(f"- start-up a profile adds: CPU time median {statistics.median(added):.2f} s, max {max(added):.2f} s "
          f"(base recognizer {statistics.median(s['base_cpu'] for s in startup.values()):.2f} s CPU); wall on the "
          f"loaded machine median {statistics.median(wall):.2f} s, max {max(wall):.2f} s "
          f"(base {statistics.median(s['base'] for s in startup.values()):.2f} s)")
    print_columns_timing(t, results, columns, loads, elapsed)


def print_columns_timing(t: dict, results: dict, columns: list[str], loads: list[float], elapsed: float) -> None:
    for column in columns:
        lat = t[column]["all|clean"].latencies + t[column]["all|20dB"].latencies
        cpu = t[column]["all|clean"].latencies_cpu + t[column]["all|20dB"].latencies_cpu
        tasks, outputs = results[column]
        compute = sum(o["compute"] for o in outputs)
        duration = sum(o["duration"] for o in outputs)
        commands = [o["compute"] for (_, c), o in zip(tasks, outputs) if c.kind == "command"]
        print(f"- {column}: end of speech -> intent p50 {1000 * percentile(lat, .5):.0f} ms, "
              f"p95 {1000 * percentile(lat, .95):.0f} ms wall on the loaded machine, p50 {1000 * percentile(cpu, .5):.0f} "
              f"ms, p95 {1000 * percentile(cpu, .95):.0f} ms with CPU time for compute (right intents, clean and 20 dB);"
              f" wall compute per command clip mean {statistics.mean(commands):.2f} s; real-time factor "
              f"{compute / duration:.2f} wall")
    print(f"- machine load (1-min average) at start, after enrollment, after each column: "
          + ", ".join(f"{x:.1f}" for x in loads) + " (2 cores, shared)")
    print(f"- whole run: {elapsed / 60:.1f} min (of several runs merged by --report: the longest)")


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def print_goals(t: dict, args: Any, enrolled: list[dict], startup: dict, columns: list[str]) -> None:
    print("\n## Goals (issue 12)\n")
    if PROFILE not in t or BASE not in t or not startup:
        return
    p, b = t[PROFILE], t[BASE]
    for voice in args.voices:
        c, n = p.get(f"{voice}|clean"), p.get(f"{voice}|20dB")
        parts = []
        if c:
            ok = (pct(c.correct, c.n) >= 97 and pct(c.wrong_motion, c.n) <= 1 and pct(c.false_stops, c.quiet) <= 1)
            parts.append(f"clean {cell(c)} {verdict(ok)}")
        if n:
            parts.append(f"20 dB {pct(n.correct, n.n):.1f} % {verdict(pct(n.correct, n.n) >= 90)}")
        wm = max(pct(b[k].wrong_motion, b[k].n) for k in (f"{voice}|{x}" for x in args.conditions) if k in b)
        parts.append(f"without profile wrong motions {wm:.1f} % {verdict(wm <= 1)}")
        print(f"- {voice}: " + "; ".join(parts))
    print(f"  (goals: {GOALS['clean']}; 20 dB {GOALS['20dB']}; {GOALS['base']})")
    for column in columns:
        s = t[column]["all|oog"]
        print(f"- out-of-grammar false accepts, {column}: {pct(s.wrong, s.n):.1f} % "
              f"{verdict(pct(s.wrong, s.n) <= 2)} ({GOALS['oog']})")
    adapt = max(e["adaptation_seconds"] for e in enrolled)
    added = max(s["profile_cpu"] - s["base_cpu"] for s in startup.values())
    print(f"- adaptation max {adapt:.1f} s {verdict(adapt <= 60)} ({GOALS['adaptation']})")
    print(f"- profile start-up max {added:.2f} s CPU time {verdict(added <= 0.3)} ({GOALS['startup']})")
    for column in columns:
        lat = t[column]["all|clean"].latencies_cpu + t[column]["all|20dB"].latencies_cpu
        p95 = 1000 * percentile(lat, .95)
        print(f"- latency p95 with CPU time for compute, {column}: {p95:.0f} ms {verdict(p95 <= 400)} "
              f"({GOALS['latency']}; wall-clock figures above are the loaded machine's)")
