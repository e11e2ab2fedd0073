"""The voice half: PortAudio, the microphone (opens, delivers, its level moves), the recognizer and profile.

Each reuses what the console runs: ``MicrophoneSource`` (console/voice/audio.py) for the device, with its own
one-line reasons, and ``recognizers.create`` with the configured grammar files, backend, model and profile.
A microphone that opens but delivers exact silence (muted, the wrong input) is the case people lose an hour
on, because everything "works" and nothing is ever heard: hence the level check. A real input always has a
noise floor that varies from block to block; digital zeros, or one constant value, do not.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from console.doctor.findings import Finding, failed, passed, skipped
from console.voice import audio

LISTEN_S = 1.0  # audio looked at for the level
MOVES_DB = 0.05  # the level must vary at least this much over LISTEN_S
SILENT_DBFS = -100.0  # ... and rise above this somewhere

DEVICE_FIX = ("list the inputs with `python3 -m sounddevice` and set [voice] device (a name or an index) in the "
              "config; the console still runs with voice off")


def check_portaudio() -> Finding:
    check = "PortAudio"
    try:
        import sounddevice
    except OSError as err:
        return failed(check, f"the PortAudio library is missing ({err})",
                      "sudo apt install libportaudio2 (Debian/Ubuntu), then run the doctor again")
    return passed(check, sounddevice.get_portaudio_version()[1])


async def _listen(device: str | None, seconds: float) -> tuple[str, list[float]]:
    source = audio.MicrophoneSource(device or None)
    levels: list[float] = []
    try:
        async for block in source:
            levels.append(block.level_dbfs)
            if block.audio_time >= seconds:
                break
    finally:
        source.close()
    return getattr(source, "device_name", str(device or "default")), levels


def listen(device: str | None, seconds: float = LISTEN_S) -> tuple[str, list[float]] | audio.AudioUnavailable:
    """Open the input, read ``seconds`` of it: (device name, block levels in dBFS), or why it failed."""
    try:
        return asyncio.run(_listen(device, seconds))
    except audio.AudioUnavailable as err:
        return err


def microphone_findings(device: str | None, portaudio_ok: bool, seconds: float = LISTEN_S) -> list[Finding]:
    """Two findings: the device opens and delivers; its level moves."""
    opens, level = "microphone", "microphone level"
    if not portaudio_ok:
        return [skipped(opens, "no PortAudio"), skipped(level, "no PortAudio")]
    started = time.monotonic()
    heard = listen(device, seconds)
    if isinstance(heard, audio.AudioUnavailable):
        reason = str(heard).split("; ")[0]  # its own advice is the generic one: ours names the config key
        reason = reason.replace("no input device None", "no default input device")
        return [failed(opens, reason, DEVICE_FIX), skipped(level, "the microphone did not open")]
    name, levels = heard
    took = time.monotonic() - started
    found = [passed(opens, f"{name!r} opens and delivers audio ({len(levels)} blocks in {took:.1f} s)")]
    if not levels:
        return found + [failed(level, "no audio arrived", DEVICE_FIX)]
    low, high = min(levels), max(levels)
    if high < SILENT_DBFS or high - low < MOVES_DB:
        found.append(failed(level, f"the level stays at {high:.0f} dBFS: the input delivers silence",
                            "unmute the microphone and raise its capture level (alsamixer, pavucontrol), or "
                            "pick another [voice] device"))
    else:
        found.append(passed(level, f"moves between {low:.0f} and {high:.0f} dBFS"))
    return found


def check_recognizer(voice: Any) -> Finding:
    """The configured backend, model, grammar files and profile load as the console would load them."""
    from console.voice import grammar as grammar_module
    from console.voice import recognizers

    check = "recognizer"
    started = time.monotonic()
    try:
        grammar = grammar_module.load_grammar([Path(p) for p in voice.grammar_files])
        recognizer = recognizers.create(voice.backend, grammar, voice.model or None, profile=voice.profile or None)
    except recognizers.ModelUnavailable as err:
        return failed(check, str(err), "`armconsole models` says what is installed and how to get a model")
    except Exception as err:  # noqa: BLE001 - a bad grammar file, a broken model: say it in one line
        return failed(check, str(err) or type(err).__name__,
                      "correct [voice] grammar_files / model / profile in the config, or clear them")
    problem = getattr(recognizer, "profile_problem", None)
    if problem:
        return failed(check, f"voice profile {voice.profile!r}: {problem}",
                      f"train it again (`armconsole train {voice.profile}`) or clear [voice] profile")
    profile = f" with voice profile {voice.profile!r}" if voice.profile else ""
    return passed(check, f"{voice.backend}{profile} loads with the command grammar "
                  f"({time.monotonic() - started:.1f} s)")
