"""The voice part of the engine's interface: listening modes, WAV files, and what the recognizer reports.

A mixin of ``Engine`` (console/engine/core.py), like ``CalibrationControls``: the facade stays one class, this
seam (the voice pipeline's callbacks and the listening switch) lives in its own module. Everything here runs on
the engine's loop; ``VoicePipeline`` (voice.py) calls the ``on_*`` methods there.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from console.engine.core import Engine

LISTEN_MODES = ("on", "off", "push_to_talk")


class VoiceControls:
    """Listening, WAV files, and the voice pipeline's callbacks (see console/engine/api.py)."""

    async def set_listening(self: Engine, mode: str) -> bool:
        """"on" (the microphone feeds the recognizer), "off" (microphone closed), or "push_to_talk" (the
        microphone is open but feeds the recognizer only while ``push_to_talk(True)``).

        A microphone that cannot be opened leaves listening "off" with the reason in ``voice_reason`` (and
        an `error` event); the keyboard, typed commands and WAV files still work. Returns False then.
        """
        if mode not in LISTEN_MODES:
            self.fail(f"listening mode must be one of {', '.join(LISTEN_MODES)}, not {mode!r}")
            return False
        ok = True
        if mode == "off":
            if self.voice is not None:
                self.voice.close_microphone()
        else:
            voice = await self._ensure_voice()
            ok = voice is not None
            if voice is not None:
                try:
                    await voice.open_microphone()
                except Exception as err:  # noqa: BLE001 - AudioUnavailable: no device, no PortAudio
                    self._state.voice_reason = f"microphone: {err}"
                    self.fail(self._state.voice_reason)
                    ok = False
        self._state.listening = mode if ok else "off"
        self.emit("listening", mode=self._state.listening, available=self._state.voice_available,
                  reason=self._state.voice_reason)
        return ok

    async def play_wav(self: Engine, path: str | Path, realtime: bool = True, wait: bool = True) -> bool:
        """Feed a WAV file through the real recognizer into the same pipeline as the microphone (demo, tests).

        Returns once the file has been decoded and (with ``wait``) its commands have run or been refused.
        """
        voice = await self._ensure_voice()
        if voice is None:
            return False
        ok = await voice.play_file(Path(path), realtime)
        if wait:
            await self.wait_idle()
        return ok

    async def use_voice_profile(self: Engine, name: str) -> str | None:
        """Switch the running console to voice profile ``name`` ("" for the base model), e.g. right after
        training one. The new recognizer is started first and only replaces the old one if the profile loads:
        a missing, corrupt or foreign profile leaves voice exactly as it was (one error says why). Listening
        goes on in the same mode, on the new recognizer. Returns None when ``name`` is in use, else why not.
        """
        from console.engine.voice import VoicePipeline

        voice = self.config.voice
        if name and voice.backend != "pocketsphinx":
            problem = f"voice profiles adapt pocketsphinx; the console runs {voice.backend}"
            self.fail(problem)
            return problem
        kept = voice.profile, self._state.voice_profile, self._state.voice_profile_problem
        voice.profile = name
        fresh = VoicePipeline(self)
        try:
            await fresh.open()  # reports the profile's problem itself (on_voice_profile)
            problem = self._state.voice_profile_problem if name else ""
        except Exception as err:  # noqa: BLE001 - the recognizer would not start: keep the running one
            problem = str(err)
            self.fail(f"voice profile {name!r} is not in use: {problem}")
        if problem:
            voice.profile, self._state.voice_profile, self._state.voice_profile_problem = kept
            await fresh.close()
            self.publisher.publish(now=True)
            return problem
        mode, old = self._state.listening, self.voice
        self._adopt(fresh)
        if old is not None:
            await old.close()
        if mode != "off":
            await self.set_listening(mode)
        self.emit("voice_profile", name=name)
        self.publisher.publish(now=True)
        return None

    async def _ensure_voice(self: Engine) -> Any:
        if self.voice is not None:
            return self.voice
        from console.engine.voice import VoicePipeline

        voice = VoicePipeline(self)
        try:
            await voice.open()
        except Exception as err:  # noqa: BLE001 - no model, no backend: the console goes on without voice
            self._state.voice_available = False
            self._state.voice_reason = str(err)
            self.fail(f"voice is unavailable: {err}")
            return None
        self._adopt(voice)
        return voice

    def _adopt(self: Engine, voice: Any) -> None:
        """``voice`` (an open VoicePipeline) is the engine's recognizer from now on."""
        self._state.voice_available = True
        self._state.voice_reason = ""
        self.voice = voice

    # called by the voice pipeline on the loop -------------------------------------------------------

    def on_speech_stop(self: Engine, word: str, text: str, heard_t: float | None = None) -> None:
        """A stop word heard in a recognizer result (partial or final): act before anything else.

        ``heard_t`` is when the recognizer thread saw it; the event reports the hand-over latency.
        """
        detail: dict[str, Any] = {"text": text}
        if heard_t is not None:
            detail["latency_ms"] = round((time.monotonic() - heard_t) * 1000.0, 3)
        if word == "emergency_stop":
            self.emergency_stop("voice", **detail)
        else:
            self.halt("voice", **detail)

    def on_partial(self: Engine, text: str) -> None:
        self._state.partial_text = text
        self.emit("transcript", kind="partial", text=text, confidence=0.0)

    def on_final(self: Engine, text: str, confidence: float, acted_stop: str | None, rejected: str | None = None) -> None:
        """A final result, judged by the interpreter (console.voice.interpreter): a recognizer-rejected final
        is shown and refused, never parsed into motion; a wordless final nobody rejected is no utterance
        (only the partial text is cleared). ``acted_stop``: the stop its stop words already acted on."""
        self._state.partial_text = ""
        heard = self.interpreter.final(text, confidence, rejected, acted_stop)
        if not heard.is_utterance:
            return
        self.publisher.heard(text, confidence)
        self.emit("transcript", kind="final", text=text, confidence=round(confidence, 4), rejected=rejected)
        self.dispatcher.dispatch(heard, "voice")

    def push_to_talk(self: Engine, active: bool) -> None:
        """In push_to_talk mode the microphone feeds the recognizer only while this is active (a toggle key)."""
        if self.voice is not None:
            self.voice.set_talking(active)
        self.emit("talk", active=bool(active))

    def on_voice_profile(self: Engine, name: str, problem: str) -> None:
        """The recognizer started: ``name`` the profile it uses ("" the base model), ``problem`` why the
        configured one is not in use. A profile that cannot be used stops nothing: one error, voice goes on."""
        self._state.voice_profile, self._state.voice_profile_problem = name, problem
        if problem:
            self.fail(f"voice profile: {problem}")

    def on_level(self: Engine, dbfs: float) -> None:
        self._state.mic_level_dbfs = dbfs
        self.emit("level", dbfs=round(dbfs, 1))

    def on_voice_died(self: Engine, voice: Any) -> None:
        """The recognizer process ended (crashed, killed): report it; the next use starts a fresh one."""
        if self.voice is voice:
            self.voice = None
            self._state.voice_available = False
            self.spawn(voice.close())  # its microphone and threads
            if not self._stopping:
                self.on_voice_error("the speech recognizer stopped; it restarts on the next use")

    def on_voice_error(self: Engine, message: str) -> None:
        """The recognizer failed, or the microphone went away: voice is off, everything else goes on."""
        self._state.voice_reason = message
        self.fail(message)
        if self._state.listening != "off":
            self._state.listening = "off"
            if self.voice is not None:
                self.voice.close_microphone()
            self.emit("listening", mode="off", available=self._state.voice_available, reason=message)
