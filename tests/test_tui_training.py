"""The "Train my voice" screen, driven with Textual's pilot: the real engine on the simulated arm, the real
microphone code path fed by a private PulseAudio null sink (tests/fixtures/engine.py's ``PulseMicrophone``),
the real checks and the real build.

Test-sized: five prompts. The prompts are commands ("open claw a little bit"), and the engine was listening
to the same microphone when training began: nothing said during training may reach it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from console.tui.app import ArmConsoleApp
from console.tui.screens.training import TrainingScreen
from console.tui.widgets.voice import VoicePanel
from console.voice import profiles
from console.voice.recognizers import sphinx_adaptation
from tests.fixtures.app import wait_until
from tests.helpers import require_tool

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

SIZE = (100, 32)
COUNT = 5
VOICE = "flite:slt"
NO_SPEECH_S = 6.0  # a take's wait for speech: paplay can take seconds to start on a loaded machine


async def say_prompt(pilot, screen: TrainingScreen, mic, clips) -> str:
    """Speak the prompt the screen shows until it is accepted; its id."""
    while True:
        prompt = screen.prompt
        accepted, rejected = screen.accepted, screen.rejected_takes
        player = mic.play(clips.clip(prompt.text, VOICE))
        await wait_until(pilot, lambda: player.poll() is not None, 60, "the clip played")
        await wait_until(pilot, lambda: screen.accepted > accepted or screen.rejected_takes > rejected, 60,
                         f"a verdict on {prompt.prompt_id}")
        if screen.accepted > accepted:
            return prompt.prompt_id
        await wait_until(pilot, lambda: screen.prompt is not prompt, 10, "the prompt asked again")
        assert screen.prompt.prompt_id == prompt.prompt_id, f"{prompt.prompt_id} given up: {screen.rejections}"


async def test_the_training_screen_walks_the_prompts_rejects_silence_and_resumes(
        live_engine, pulse_microphone, clips, console_env: Path) -> None:
    for tool in ("sphinx_fe", "pocketsphinx_mdef_convert", str(sphinx_adaptation.SPHINXTRAIN_DIR / "bw")):
        require_tool(tool)
    mic, engine = pulse_microphone, live_engine
    app = ArmConsoleApp(engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await wait_until(pilot, lambda: app.engine_started and engine.state.link.up, 30, "the engine up")
        app.set_listening("on")
        await wait_until(pilot, lambda: engine.state.listening == "on", 30, "the engine listening")
        joints = engine.state.joints

        await pilot.press("T")  # the key (binding id voice_training) opens the screen ...
        await wait_until(pilot, lambda: isinstance(app.screen, TrainingScreen), 5, "the training screen")
        await wait_until(pilot, lambda: engine.state.listening == "off", 10, "the engine's listening paused")
        await pilot.press("escape")
        await wait_until(pilot, lambda: not isinstance(app.screen, TrainingScreen), 5, "back on the console")
        await wait_until(pilot, lambda: engine.state.listening == "on", 30, "listening restored")
        assert "Train my voice" in [title for title, _, _ in app_commands(app)]  # ... and the palette

        since = len(engine.state.errors)
        base_recognizer = engine.voice.recognizer_pid
        assert engine.state.voice_profile == ""
        app.open_training("tester", count=COUNT, no_speech_s=NO_SPEECH_S)
        screen = await wait_until(pilot, lambda: app.screen if isinstance(app.screen, TrainingScreen) else None,
                                  5, "the training screen")
        await wait_until(pilot, lambda: screen.prompt is not None, 60, "the first prompt")
        assert (screen.prompt.prompt_id, screen.prompt.position, screen.total) == ("p01", 1, COUNT)
        assert engine.state.listening == "off"
        app.set_listening("on")  # refused while training (a notification says why)
        await pilot.pause()
        assert engine.state.listening == "off"

        # say nothing: the silent take is rejected with its reason and the prompt asked again
        await wait_until(pilot, lambda: screen.rejections, 30, "the silent take rejected")
        assert "no speech" in screen.rejections[0]
        await wait_until(pilot, lambda: screen.prompt.attempt == 2, 10, "p01 asked again")
        assert screen.prompt.prompt_id == "p01"
        assert await say_prompt(pilot, screen, mic, clips) == "p01"
        await wait_until(pilot, lambda: screen.prompt.prompt_id == "p02", 10, "the next prompt")
        assert await say_prompt(pilot, screen, mic, clips) == "p02"
        assert screen.spoke  # the level meter showed the speech
        assert "no speech" in screen.query_one("#training-rejections").render().plain  # and the reason
        await wait_until(pilot, lambda: screen.prompt.prompt_id == "p03", 10, "the third prompt")
        await pilot.press("escape")  # leave halfway: the two accepted takes are kept
        await wait_until(pilot, lambda: engine.state.listening == "on", 30, "listening restored")
        pending = profiles.voices_dir() / ".pending" / "tester"
        assert sorted(p.name for p in pending.glob("*.wav")) == ["p01.wav", "p02.wav"]

        app.open_training("tester", no_speech_s=NO_SPEECH_S)  # a pending session keeps its own prompts
        screen = await wait_until(pilot, lambda: app.screen if isinstance(app.screen, TrainingScreen) else None,
                                  5, "the training screen again")
        await wait_until(pilot, lambda: screen.prompt is not None, 60, "the prompt it resumes at")
        assert screen.prompt.prompt_id == "p03" and screen.accepted == 2
        progress = screen.query_one("#training-progress").render().plain
        assert f"prompt 3 of {COUNT}" in progress and "2 accepted" in progress
        for expected in ("p03", "p04", "p05"):
            await wait_until(pilot, lambda: screen.prompt.prompt_id == expected, 10, f"prompt {expected}")
            assert await say_prompt(pilot, screen, mic, clips) == expected
        await wait_until(pilot, lambda: screen.finished, 120, "the profile built")
        assert "built from 5 recordings" in screen.result and '[voice] profile = "tester"' in screen.result
        assert "--profile tester" in screen.result and str(profiles.voices_dir() / "tester") in screen.result
        assert not pending.exists()
        # the running console switched to it: a new recognizer process with the profile, listening as before
        assert "in use now" in screen.result and engine.state.voice_profile == "tester"
        assert engine.voice.recognizer_pid not in (None, base_recognizer)
        await pilot.press("escape")
        await wait_until(pilot, lambda: engine.state.listening == "on", 30, "listening restored")
        # the palette offers the way back (and no switch to the profile in use), and it works while listening
        titles = [title for title, _, _ in app_commands(app)]
        assert "Voice profile: base model" in titles and "Voice profile: tester" not in titles
        next(cb for title, _, cb in app_commands(app) if title == "Voice profile: base model")()
        await wait_until(pilot, lambda: engine.state.voice_profile == "", 60, "back on the base model")
        assert "Voice profile: tester" in [title for title, _, _ in app_commands(app)]
        await wait_until(pilot, lambda: engine.state.listening == "on", 30, "listening on the new recognizer")

        # nothing said during training reached the engine: no transcript, no intent, no motion
        assert engine.state.last_final is None and engine.state.last_intent is None
        assert engine.state.joints == joints
        assert not [e for e in list(engine.state.errors)[since:] if "voice" in str(e)]
    resolved = profiles.resolve("tester", sphinx_adaptation.model_identity())
    assert len(resolved.metadata["prompts"]) == COUNT


def app_commands(app):
    from console.tui.commands import console_commands

    return list(console_commands(app))


def test_the_voice_panel_names_the_profile_or_why_the_base_model_is_used(frozen_engine) -> None:
    state = frozen_engine.state
    panel = VoicePanel()
    state.voice_available = True
    assert "voice" not in panel.render_markup(state, 60).split("\n")[0]  # no profile: the line as before
    state.voice_profile = "anna"
    assert "anna" in panel.render_markup(state, 60).split("\n")[0]
    state.voice_profile, state.voice_profile_problem = "", "/x/anna/profile.json: missing; using the base model"
    first = panel.render_markup(state, 60).split("\n")[0]
    assert "base model" in first and "/x/anna/profile.json: missing" in first and "using the base" not in first
