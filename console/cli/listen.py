"""``armconsole listen``: speech to intents from WAV files, raw PCM on stdin, or the microphone.

The recognizer (and its model) is loaded once for all the files. With ``--json`` every line is one object
carrying its ``file`` ("-" for stdin, "mic" for the microphone) and ``type``: ``partial`` and ``final``
(recognizer output), then ``intent`` (name, slots) or ``rejected`` (reason), each with its ``confidence``
and the ``audio_time`` (s into the audio) at which it was produced. Nothing is ever sent to an arm here.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

EXIT_NO_AUDIO = 3


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "listen", help="recognize spoken commands in WAV files or from the microphone",
        description="Decode WAV files (any rate or channel count), raw 16-bit PCM on stdin ('-'), or the "
                    "microphone (no FILE), and print what was heard and the command it means.")
    parser.add_argument("files", nargs="*", metavar="FILE", help="WAV files; '-' reads raw s16le PCM from stdin")
    parser.add_argument("--backend", choices=("pocketsphinx", "vosk"), help="recognizer (default: config)")
    parser.add_argument("--model", metavar="PATH", help="vosk model folder (default: config or VOSK_MODEL_PATH)")
    parser.add_argument("--profile", metavar="NAME", help="voice profile (armconsole train; default: config)")
    parser.add_argument("--device", help="microphone name or index (default: config, else the default input)")
    parser.add_argument("--rate", type=int, default=16000, help="sample rate of raw PCM on stdin")
    parser.add_argument("--realtime", action="store_true", help="pace files like a live input")
    parser.add_argument("--partials", action="store_true", help="also print partial results (always in --json)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.set_defaults(handler=run_listen)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    from console.config import load_config

    voice = load_config(args.config).voice
    return {
        "backend": args.backend or voice.backend,
        "model": args.model or voice.model or None,
        "device": args.device if args.device is not None else (voice.device or None),
        "grammar_files": list(voice.grammar_files),
        "min_confidence": float(voice.min_confidence),
        "profile": args.profile if args.profile is not None else (voice.profile or None),
    }


def _device(value: str | None) -> int | str | None:
    if value is None or value == "":
        return None
    return int(value) if value.isdigit() else value


def run_listen(args: argparse.Namespace) -> int:
    import asyncio
    from pathlib import Path

    from console.voice import grammar as grammar_module
    from console.voice import recognizers
    from console.voice.audio import MicrophoneSource, StdinSource, WavSource, check_wav
    from console.voice.listening import listen

    settings = _settings(args)
    for file in args.files:
        if file != "-":
            check_wav(file)  # every file's problem is one line before the recognizer loads
    grammar = grammar_module.load_grammar([Path(p) for p in settings["grammar_files"]])
    recognizer = recognizers.create(settings["backend"], grammar, settings["model"], profile=settings["profile"])
    problem = getattr(recognizer, "profile_problem", None)
    if problem:
        print(f"armconsole: voice profile: {problem}", file=sys.stderr)
    show_partials = args.json or args.partials

    def emit(name: str, event) -> None:
        if event.type == "partial" and not show_partials:
            return
        if args.json:
            print(json.dumps({"file": name, **event.to_json()}, ensure_ascii=False), flush=True)
        else:
            print(_human(name, event), flush=True)

    async def run_source(name: str, source) -> None:
        async for event in listen(source, recognizer, grammar, min_confidence=settings["min_confidence"]):
            emit(name, event)

    async def main() -> int:
        if not args.files:
            if not args.json:
                print("listening on the microphone; Ctrl-C to stop", file=sys.stderr)
            await run_source("mic", MicrophoneSource(_device(settings["device"])))
            return 0
        for file in args.files:
            if file == "-":
                await run_source("-", StdinSource(rate=args.rate))
            else:
                await run_source(file, WavSource(file, realtime=args.realtime))
            recognizer.reset()
        return 0

    return asyncio.run(main())


def _human(name: str, event) -> str:
    where = f"{name} @{event.audio_time:6.2f}s"
    if event.type == "intent":
        slots = " ".join(f"{k}={v}" for k, v in event.slots.items())
        origin = " (from partial)" if event.from_partial else ""
        return f"{where}  -> {event.name} {slots}{origin}  [{event.confidence:.2f}]"
    if event.type == "rejected":
        return f"{where}  rejected: {event.reason}  (heard {event.text!r})"
    return f"{where}  {event.type}: {event.text}"
