"""Regenerate the demo recordings: ``python tools/make_demo_clips.py`` (needs espeak-ng and sox).

They land in console/tui/demo/, where the console finds them (``console.tui.app.DEMO_DIR``).

The TUI's demo (no microphone) plays these through the *real* recognizer, so
each clip must be one the default pocketsphinx grammar decoder accepts. espeak
is recognized unevenly (DESIGN.md section 6), so each phrase has the espeak
voice and rate that was measured to pass here; the script checks every clip
with the recognizer and fails loudly if one no longer decodes to its text.
A -40 dB noise floor is added because exact digital silence decodes worse.

Measured here: the outcome also depends on what the long-lived recognizer
heard before (espeak commands played first to a fresh recognizer were mostly
refused, the same clips later accepted), so the demo opens with a spoken
introduction that is not a command, and the check plays the clips in demo
order through a real engine, as the TUI does.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import wave
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# Run as a script (python tools/x.py), the repository is not on the path: use this checkout's console.
sys.path.insert(0, str(REPO))

from console.voice.audio import write_wav  # noqa: E402

#: Where the runtime looks for the demo (the same folder as console.tui.app.DEMO_DIR, in this checkout).
DEMO_DIR = REPO / "console" / "tui" / "demo"
RATE = 16000

#: What the first clip says. It is not a command: the demo shows that speech outside the grammar is
#: refused and moves nothing, and (measured here) a few seconds of speech first let the recognizer's
#: running normalisation settle, after which espeak commands are accepted far more often.
INTRODUCTION = "hello, this is the arm console demo. here are a few spoken commands for the robot arm"

#: (file stem, the command it must become ("" = none), espeak-ng voice, words per minute). Each voice and
#: rate was picked where its neighbours (the same voice at 140 and 160 wpm) decode to the command too, so a
#: small change in the recognizer does not silently break the demo.
CLIPS = (
    ("00-hello", "", "en-us", 160),  # the introduction below: not a command, so nothing may move
    ("01-turn-the-base-left", "turn the base left", "en-us+f2", 150),
    ("02-open-the-gripper", "open the gripper", "en-us+m3", 150),
    ("03-swing-right", "swing right", "en-us", 150),
    ("04-raise-the-wrist", "raise the wrist", "en-us", 150),
    ("05-go-to-the-home-position", "go to the home position", "en-us+m3", 150),
)


def synthesize(text: str, voice: str, wpm: int, out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.wav"
        subprocess.run(["espeak-ng", "-v", voice, "-s", str(wpm), "-w", str(raw), text], check=True)
        padded = Path(tmp) / "padded.wav"
        subprocess.run(["sox", "-R", str(raw), "-r", str(RATE), "-c", "1", "-b", "16", str(padded), "pad", "0.4", "0.8"],
                       check=True)
        with wave.open(str(padded)) as w:
            samples = np.frombuffer(w.readframes(w.getnframes()), np.int16).astype(np.float64)
    floor = np.random.default_rng(7).normal(0.0, 32767 * 10 ** (-40 / 20), samples.size)
    write_wav(out, samples + floor, RATE)


async def check_through_the_engine(paths: list[Path]) -> list[tuple[Path, list[str]]]:
    """Play the clips in order through a real engine on the simulated arm, as the demo does.

    Returns, per clip, the texts of the intents it produced (the recognizer's
    accepted finals); the engine's voice pipeline (VAD, rejection) is the judge.
    """
    from console.config import Config
    from console.engine import Engine

    config = Config()
    config.voice.listen = "off"
    config.poses.file = str(Path(tempfile.mkdtemp()) / "poses.toml")
    engine = Engine(config, sim=True, listen="off", interactive=False)
    heard: list[str] = []
    engine.subscribe(lambda e: heard.append(e.data["text"]) if e.type == "intent" else None)
    await engine.start()
    results = []
    try:
        for path in paths:
            heard.clear()
            await engine.play_wav(path, realtime=True)  # as the demo plays them
            results.append((path, list(heard)))
    finally:
        await engine.shutdown()
    return results


def main() -> int:
    import asyncio

    for old in DEMO_DIR.glob("*.wav"):
        old.unlink()
    paths = []
    for stem, text, voice, wpm in CLIPS:
        paths.append(DEMO_DIR / f"{stem}.wav")
        synthesize(text or INTRODUCTION, voice, wpm, paths[-1])
    failures = 0
    for (path, heard), (_, text, _, _) in zip(asyncio.run(check_through_the_engine(paths)), CLIPS):
        ok = heard == ([text] if text else [])
        failures += not ok
        print(f"{'ok  ' if ok else 'FAIL'} {path.name}: heard {heard}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
