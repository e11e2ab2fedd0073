"""The console driven as a user drives it (Textual's pilot), with the real engine and the real simulated arm.

Nothing is mocked: ``live_engine`` is the real Engine, which starts
firmware/build/armsim (the firmware's C core on a pty) and talks to it over
the real ArmLink; speech is a committed espeak-ng WAV through the real
pocketsphinx recognizer. "On the wire" is checked against the firmware itself:
its STATUS reply and the pulses it prints in debug mode.
"""

from __future__ import annotations

import asyncio
import tomllib
from pathlib import Path

import pytest
from textual import events

from console.tui.app import ArmConsoleApp, demo_clips
from console.tui.widgets.intent import IntentPanel
from console.tui.widgets.joints import JointsPanel
from console.tui.widgets.link import LinkPanel
from console.tui.widgets.voice import VoicePanel
from tests.fixtures.app import wait_until
from tests.fixtures.engine import board_pulses, board_status, state_shows_the_board
from tests.helpers import require_tool
from tests.link_helpers import frames_pass

pytestmark = pytest.mark.timeout(120)

SIZE = (100, 32)


def text_of(widget) -> str:
    """What a panel shows right now, as plain text."""
    if isinstance(widget, LinkPanel):
        return str(widget.query_one("#link-text").render())
    return widget.render().plain


def channel(engine, joint: str) -> int:
    return engine.model.joint(joint).channel


async def started(pilot, app) -> None:
    await wait_until(pilot, lambda: app.engine_started and app.engine.state.link.up, 20, "the engine and link up")
    await pilot.pause()  # until the app has handled what that brought


async def idle(pilot, engine, timeout: float = 15) -> None:
    await wait_until(pilot, lambda: not engine.state.moving, timeout, "the motion to finish")


async def test_a_jog_key_changes_the_target_and_the_pulse_on_the_armsim(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        before_target = engine.state.targets[0]
        before_wire = (await board_pulses(engine))[channel(engine, "base")]

        await pilot.press("q")  # base +, one step
        step = app.steps.joint_deg
        await wait_until(pilot, lambda: abs(engine.state.targets[0] - (before_target + step)) < 1e-6, 5,
                         "the base target to move by one step")
        await idle(pilot, engine)

        pulse = engine.state.pulses_us["base"]
        assert pulse != before_wire
        assert (await board_pulses(engine))[channel(engine, "base")] == pulse  # what the firmware outputs
        await wait_until(pilot, lambda: engine.sim_arm.last_pulses()[channel(engine, "base")] == pulse, 5,
                         "its PWM trace to agree")
        shown = text_of(app.screen.query_one(JointsPanel)).splitlines()[0]
        assert f"{before_target + step:+.1f}" in shown and str(pulse) in shown


async def test_ctrl_z_undoes_a_jog_and_the_board_is_back_where_it_was(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        assert await engine.execute("open the gripper")  # every servo driven: the board has a pose to return to
        before = list(engine.state.joints)
        before_wire = await board_pulses(engine)
        await pilot.press("q")
        await wait_until(pilot, lambda: engine.state.moving or engine.state.joints[0] != before[0], 5, "the jog")
        await idle(pilot, engine)
        assert engine.state.joints[0] != before[0]
        await pilot.press("ctrl+z")
        await wait_until(pilot, lambda: engine.state.last_plan and "undoing" in engine.state.last_plan["description"],
                         5, "the undo planned")
        await idle(pilot, engine)
        assert engine.state.joints == pytest.approx(before, abs=0.05)
        assert await board_pulses(engine) == before_wire


async def test_a_spoken_command_flows_to_transcript_intent_joints_and_wire(live_engine, clips) -> None:
    require_tool("flite")
    clip = clips.clip("rotate the base right twenty degrees")  # flite's slt voice, 16 kHz mono
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        start = engine.state.joints[0]
        app.play_demo_clip(clip)  # what the n key and the palette's "Demo: play" do, with this recording
        await wait_until(pilot, lambda: engine.state.last_final is not None, 30, "a final transcript")
        await wait_until(pilot, lambda: abs(engine.state.targets[0] - start) > 1, 10, "the base target to change")
        await idle(pilot, engine)
        joints = app.screen.query_one(JointsPanel)
        await wait_until(pilot, lambda: f"{engine.state.joints[0]:+.1f}" in text_of(joints), 5,
                         "the joints panel to show where the base stopped")

        assert "rotate the base right twenty degrees" in text_of(app.screen.query_one(VoicePanel))
        intent_text = text_of(app.screen.query_one(IntentPanel))
        assert "jog" in intent_text and "joint=base" in intent_text and "degrees=20" in intent_text
        assert abs(abs(engine.state.joints[0] - start) - 20) < 0.5
        assert f"{engine.state.joints[0]:+.1f}" in text_of(app.screen.query_one(JointsPanel)).splitlines()[0]
        assert (await board_pulses(engine))[channel(engine, "base")] == engine.state.pulses_us["base"]


async def test_the_demo_plays_every_bundled_recording_through_the_real_recognizer(live_engine) -> None:
    """No microphone, simulated arm: the demo starts by itself; its introduction is refused (not a
    command, nothing moves) and each command clip becomes its command."""
    from tools.make_demo_clips import CLIPS

    app = ArmConsoleApp(live_engine, demo="auto")
    heard: list[str] = []
    refused: list[str] = []
    live_engine.subscribe(lambda e: heard.append(e.data["text"]) if e.type == "intent" else None)
    live_engine.subscribe(lambda e: refused.append(e.data["text"]) if e.type == "rejected" else None)
    commands = [text for _, text, _, _ in CLIPS if text]
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        # Every clip ends in an intent or a refusal; the introduction is one refusal.
        await wait_until(pilot, lambda: len(heard) + len(refused) >= len(CLIPS), 90, "the whole demo")
        await idle(pilot, live_engine)
        # tools/make_demo_clips.py checks that every command is understood in order on a quiet machine; under
        # load the recognizer's second opinion sometimes refuses one. Never may it turn a clip into another command.
        assert set(heard) <= set(commands), f"the demo moved the arm on {set(heard) - set(commands)}"
        assert len(heard) >= len(commands) - 1, f"understood only {heard}"
        assert refused, "the introduction must be refused"
        assert [p.stem for p in demo_clips()] == [stem for stem, _, _, _ in CLIPS]


async def test_the_estop_key_stops_a_move_in_progress_even_from_the_command_line(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        engine.set_speed(20)
        start = engine.state.joints[0]
        await pilot.press("colon")  # focus the command line, then type as spoken
        await pilot.press(*"turn the base left eighty degrees", "enter")
        await wait_until(pilot, lambda: engine.state.moving and abs(engine.state.joints[0] - start) > 5, 10,
                         "the base to start moving")
        assert app.screen.focused is not None  # the command line still has focus
        await pilot.press("ctrl+c")
        await wait_until(pilot, lambda: engine.state.estopped and not engine.state.moving, 3, "the e-stop")

        held = await state_shows_the_board(engine)  # the engine adopts the pose the board holds after a stop
        stopped_at = engine.state.joints[0]
        assert 1 < abs(stopped_at - start) < 78  # stopped on the way
        later = await frames_pass(engine.link, 15, since=held)
        assert later.pulses == held.pulses  # the firmware holds
        assert "E-STOP" in str(app.screen.query_one("#status").render())
        # Motion keys are now disabled (greyed in the footer), and a press says why instead of moving.
        await pilot.press("escape")  # leave the command line
        assert not app.screen.active_bindings["q"].enabled
        await pilot.press("q")
        refusal = engine.motion_refusal()
        assert refusal  # the engine's own words are what the operator is told
        await wait_until(pilot, lambda: any(refusal in n.message for n in app._notifications), 3,
                         "the refusal to say why")
        assert engine.state.joints[0] == stopped_at
        # ctrl+r resumes; the key works again.
        await pilot.press("ctrl+r")
        await wait_until(pilot, lambda: not engine.state.estopped, 2, "resume")
        assert app.screen.active_bindings["q"].enabled


async def test_estop_works_on_every_screen(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        main = app.screen
        for open_keys in (["f1"], ["p"], ["P"], ["ctrl+p"]):  # help, pose editor, port chooser, palette
            await pilot.press(*open_keys)
            await wait_until(pilot, lambda: app.screen is not main, 3, f"{open_keys} to open its screen")
            screen = type(app.screen).__name__
            await pilot.press("f12")
            await wait_until(pilot, lambda: live_engine.state.estopped, 2, f"e-stop on {screen}")
            live_engine.resume()
            await pilot.press("escape")
            await wait_until(pilot, lambda: app.screen is main, 3, f"escape to close {screen}")


async def test_a_pose_saved_in_the_editor_round_trips_through_the_pose_file(live_engine, console_config) -> None:
    pose_file = Path(console_config.poses.file)
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        await pilot.press("q", "q")  # move the base away from home first
        await idle(pilot, engine)
        saved = list(engine.state.joints)

        await pilot.press("p")
        await pilot.click("#pose-name")
        await pilot.press(*"bench", "ctrl+n")
        await wait_until(pilot, lambda: pose_file.exists() and "bench" in pose_file.read_text(), 3,
                         "the pose in the pose file")
        assert tomllib.loads(pose_file.read_text())  # a valid, human-editable TOML file
        assert engine.poses.get("bench") == pytest.approx(saved, abs=0.01)
        await pilot.press("escape")

        await pilot.press("a", "a", "a", "a")  # base elsewhere
        await idle(pilot, engine)
        assert abs(engine.state.joints[0] - saved[0]) > 5

        await pilot.press("p")
        names = engine.poses.names()
        pose_list = app.screen.query_one("#pose-list")
        pose_list.highlighted = list(names).index("bench")
        await pilot.press("ctrl+g")
        await wait_until(pilot, lambda: max(abs(a - b) for a, b in zip(engine.state.joints, saved)) < 0.5, 15,
                         "the arm to arrive at the saved pose")
        await idle(pilot, engine)
        base = (await board_pulses(engine))[channel(engine, "base")]
        assert base == engine.state.pulses_us["base"]


async def test_the_pose_editor_refuses_values_outside_the_limits(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        await pilot.press("p")
        await pilot.click("#pose-name")
        await pilot.press(*"bad")
        base = app.screen.query_one("#pose-base")
        base.value = "170"  # the base's limit is far below
        await pilot.press("ctrl+s")
        message = await wait_until(pilot, lambda: (m := str(app.screen.query_one("#pose-message").render()))
                                   and "not saved" in m and m, 3, "the editor to refuse")
        assert "base" in message
        assert "bad" not in live_engine.poses.names()


async def test_the_link_panel_shows_a_disconnect_and_the_reconnect(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        panel = app.screen.query_one(LinkPanel)
        await wait_until(pilot, lambda: text_of(panel).startswith("■ up"), 3, "the panel to show up")

        await pilot.press("k")
        await wait_until(pilot, lambda: "disconnected" in text_of(panel), 5, "the panel to show the disconnect")
        assert panel.has_class("link-down")
        assert not app.screen.active_bindings["o"].enabled  # motion disabled while the link is down

        await pilot.press("k")
        await wait_until(pilot, lambda: text_of(panel).startswith("■ up"), 20, "the panel to show the reconnect")
        assert not panel.has_class("link-down")
        assert app.screen.active_bindings["o"].enabled
        assert "(simulated arm)" in text_of(panel)


async def test_leaving_the_app_stops_the_engine_and_the_simulated_arm(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        sim = live_engine.sim_arm
        assert sim.running
        await pilot.press("ctrl+q")
    assert not sim.running
    assert not live_engine.state.link.up


@pytest.mark.timing  # the motion ends within 1.5 s of the last key
async def test_a_held_jog_key_stops_when_its_autorepeat_stops(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        # At 25 % the base moves 30 deg/s, so the hold (about 0.5 s) plus the deadman (0.5 s) stays well short
        # of the twelve piled-up steps (60 deg); at the default 50 % an on-time jog gets within a degree of them.
        assert engine.set_speed(25)
        start = engine.state.joints[0]
        # A terminal's autorepeat: the same key every 40 ms and no release event. The Key events go
        # through the app's real key dispatch; pilot.press waits for the app to be idle, too slow here.
        for _ in range(12):
            app.post_message(events.Key("q", "q"))
            await asyncio.sleep(0.04)  # paces the stimulus: the autorepeat
        asked = 12 * app.steps.joint_deg
        released_at = asyncio.get_running_loop().time()
        await wait_until(pilot, lambda: app.deadman.releases == 1, 2, "the deadman")
        await idle(pilot, engine, 3)
        assert asyncio.get_running_loop().time() - released_at < 1.5
        held = await state_shows_the_board(engine)  # the engine adopts the pose the board holds after a stop
        travelled = engine.state.joints[0] - start
        assert 5 < travelled < asked - 5  # it moved while held and stopped short of the piled-up steps
        await frames_pass(engine.link, 15, since=held)
        assert engine.state.joints[0] - start == pytest.approx(travelled, abs=0.01)  # and holds there
        assert (await board_pulses(engine))[channel(engine, "base")] == engine.state.pulses_us["base"]


async def test_the_command_palette_switches_theme_and_goes_to_a_pose(live_engine) -> None:
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        await pilot.press("ctrl+p")
        await pilot.press(*"theme: light")
        await palette_found(pilot, app, "theme: light")
        await pilot.press("enter")
        await wait_until(pilot, lambda: app.theme == "light", 3, "the light theme")

        live_engine.poses.save("left", [40.0, 90.0, -90.0, 0.0, 0.0, 30.0])
        await pilot.press("ctrl+p")
        await pilot.press(*"go to pose left")
        await palette_found(pilot, app, "go to pose left")
        await pilot.press("enter")
        await wait_until(pilot, lambda: abs(live_engine.state.joints[0] - 40.0) < 0.5, 15, "the arm at pose left")


async def palette_found(pilot, app, text: str) -> None:
    """The command palette's search (it runs in the background) highlights the command named ``text``."""
    from textual.command import CommandList

    def found() -> bool:
        commands = app.screen.query_one(CommandList)
        index = commands.highlighted
        return index is not None and (commands.get_option_at_index(index).hit.text or "").lower() == text

    await wait_until(pilot, found, 5, f"the palette to highlight {text!r}")


async def test_keys_remapped_in_the_config_take_effect(live_engine, console_config) -> None:
    console_config.tui.keys = {"jog_base_plus": "z", "estop": "f10"}
    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        start = engine.state.targets[0]
        await pilot.press("q")  # no longer bound ...
        await pilot.press("z")
        await wait_until(pilot, lambda: engine.state.targets[0] > start, 3, "z to jog the base")
        await idle(pilot, engine)
        assert engine.state.targets[0] == pytest.approx(start + app.steps.joint_deg)  # ... so one step, not two
        await pilot.press("f10")
        await wait_until(pilot, lambda: engine.state.estopped, 2, "f10 to e-stop")


@pytest.mark.parametrize("answer", ["y", "n"])
async def test_a_large_fast_move_asks_first_and_the_dialog_answers(live_engine, answer) -> None:
    from console.tui.screens.confirm import ConfirmScreen

    app = ArmConsoleApp(live_engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await started(pilot, app)
        engine = live_engine
        assert engine.set_speed(100)
        start = engine.state.joints[0]
        engine.submit_text("turn the base left eighty degrees", "keyboard")
        await wait_until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5, "the confirmation dialog")
        assert "large move" in str(app.screen.query_one("#question").render())
        await pilot.press(answer)
        if answer == "y":
            await wait_until(pilot, lambda: abs(engine.state.joints[0] - start) > 70, 10, "the confirmed move")
        else:
            await wait_until(pilot, lambda: (engine.state.last_rejection or {}).get("reason") == "not confirmed", 5,
                             "the move to be refused")
            assert engine.state.joints[0] == start
        assert not isinstance(app.screen, ConfirmScreen)


async def test_the_pose_editor_renames_and_deletes_poses_in_the_pose_file(frozen_engine, console_config) -> None:
    """Rename and delete need no arm: a never-started engine with its real pose store is enough."""
    from console.tui.screens.confirm import ConfirmScreen

    pose_file = Path(console_config.poses.file)
    app = ArmConsoleApp(frozen_engine, start_engine=False, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("p")
        pose_list = await wait_until(pilot, lambda: app.screen.query("#pose-list").first(None), 3, "the pose editor")
        pose_list.highlighted = list(frozen_engine.poses.names()).index("ready")
        name = app.screen.query_one("#pose-name")
        await wait_until(pilot, lambda: name.value == "ready", 3, "highlighting to fill the fields in")
        name.value = "parked"
        await pilot.press("f2")
        await wait_until(pilot, lambda: "parked" in frozen_engine.poses.names(), 3, "the rename")
        assert "ready" not in frozen_engine.poses.names()
        assert "parked" in pose_file.read_text() and "ready" not in pose_file.read_text()

        pose_list.highlighted = list(frozen_engine.poses.names()).index("parked")
        await pilot.press("f8")
        await wait_until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 3, "the delete question")
        await pilot.press("y")
        await wait_until(pilot, lambda: "parked" not in frozen_engine.poses.names(), 3, "the delete")
        assert "parked" not in pose_file.read_text()
        assert "deleted parked" in str(app.screen.query_one("#pose-message").render())
