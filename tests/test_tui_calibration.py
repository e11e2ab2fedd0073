"""The calibration screen driven the way a person with eyes would, against armsim's miscalibrated servos.

armsim ``--miscalibrate 7`` gives every servo its own centre, gain and direction; ``--angles`` reports where
each horn physically is (the test's eyes). The test presses the screen's keys (holding a key = presses that
follow each other as the servo moves, as a terminal's autorepeat does; taps for the last microseconds) until
the physical angle reads the reference, confirms, marks the end stops, stops the test sweep with a key, and
saves. A new console on the saved config must then land commanded angles within 1 deg of the physical ones
over each joint's whole range. Also: cancel leaves the file byte-identical and the board's limits as they
were; a commented config keeps its comments; nothing heard is executed while the screen is open.

Nothing is mocked: the real engine, ArmLink, armsim and (for voice) the real recognizer on a committed WAV.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

import pytest
from textual import events

from console.arm import servo
from console.arm.model import JOINTS, ArmModel
from console.config import load_config
from console.engine import Engine
from console.engine.link_supervisor import SIM_STALL_MS
from console.tui.app import ArmConsoleApp, demo_clips
from console.tui.screens.calibration import CalibrationScreen
from console.tui.widgets.voice import VoicePanel
from tests.fixtures.app import wait_until
from tests.helpers import REPO

SIZE = (110, 40)
SEED = "7"  # every reference of this seed's servos lies within 500-2500 us
DEFAULT = ArmModel.lynx6()
CENTRE_DEG = {spec.name: spec.servo.center_deg for spec in DEFAULT.joints}

CONFIG = """# my Lynx 6 on the desk
[voice]
listen = "off"  # no microphone on this machine

[poses]
file = "{poses}"  # kept beside the config

[link]
stall_ms = {stall_ms}  # armsim shares this CPU: the stall deadline the console gives its own simulated arm

[servo.base]  # to be measured
center_us = 1500.0  # a guess
"""


def write_config(tmp_path: Path) -> Path:
    path = tmp_path / "config.toml"
    path.write_text(CONFIG.format(poses=tmp_path / "poses.toml", stall_ms=SIM_STALL_MS))
    return path


def start_arm(sim_arm_factory, tmp_path: Path):
    return sim_arm_factory(angles=tmp_path / "angles", eeprom=tmp_path / "eeprom.bin", args=("--miscalibrate", SEED))


class Operator:
    """A person at the calibration screen: looks at the arm (armsim's angles), presses keys."""

    def __init__(self, pilot, app, arm) -> None:
        self.pilot, self.app, self.arm = pilot, app, arm

    @property
    def screen(self) -> CalibrationScreen:
        assert isinstance(self.app.screen, CalibrationScreen)
        return self.app.screen

    def channel(self, joint: str) -> int:
        return DEFAULT.joint(joint).channel

    def seen(self, joint: str) -> tuple[int, float]:
        """(pulse output, physical joint angle) as the arm shows it now."""
        _, pulses, degrees = self.arm.physical()
        ch = self.channel(joint)
        return pulses[ch], CENTRE_DEG[joint] + degrees[ch]

    async def rested(self, joint: str, reads_before: int) -> None:
        """Wait until the screen is idle, has read the board since ``reads_before``, and the arm shows it."""
        screen = self.screen
        await wait_until(self.pilot, lambda: screen.idle and screen.reads > reads_before
                         and self.seen(joint)[0] == screen.board_us, 30, f"{joint} to come to rest")

    def still(self) -> bool:
        """Nothing moves or is asked for (a move may also have ended short: the link stalled under load)."""
        screen = self.screen
        return screen.pending == 0 and not self.app.engine.state.moving

    def repeat(self, key: str) -> None:
        """One autorepeat of a held key, as the terminal sends it: posted, not waited for (the pilot's
        ``press`` waits until the whole process is idle, which never happens while the arm streams)."""
        self.app.post_message(events.Key(key, None))

    async def press_and_follow(self, joint: str, key: str) -> None:
        """One repeat of a held key, then wait until the servo moved half a step: the repeats follow the
        servo, as a person holding the key watches it move."""
        before = self.seen(joint)[0]
        step = max(1, self.screen.coarse_us // 2) if key in ("up", "down") else 1
        screen = self.screen
        handled = screen.keys_handled
        self.repeat(key)
        await wait_until(self.pilot, lambda: screen.keys_handled > handled, 10, f"the {key} key to arrive")

        def followed() -> bool:
            return screen.target is None or abs(self.seen(joint)[0] - before) >= step or self.still()

        await wait_until(self.pilot, followed, 20, f"{joint} to follow the key")

    async def go_expected(self, joint: str) -> None:
        reads = self.screen.reads
        await self.pilot.press("g")
        await self.rested(joint, reads)

    async def learn_slope(self, joint: str) -> float:
        """Degrees per microsecond, signed: tap up twice and look."""
        pulse0, angle0 = self.seen(joint)
        for _ in range(2):
            reads = self.screen.reads
            await self.press_and_follow(joint, "up")
            await self.rested(joint, reads)
        pulse1, angle1 = self.seen(joint)
        assert pulse1 != pulse0
        return (angle1 - angle0) / (pulse1 - pulse0)

    async def bring_to(self, joint: str, angle: float, slope: float, tolerance: float) -> float:
        """Hold a coarse key toward ``angle`` until close, then tap fine keys (a quick run of taps, as a
        person does) until within ``tolerance``. Returns the slope (deg/us) as seen on the way."""
        origin = self.seen(joint)
        for _ in range(30):
            pulse, seen = self.seen(joint)
            if abs(pulse - origin[0]) >= 50:  # what the eye learns on the way: degrees per microsecond
                slope = (seen - origin[1]) / (pulse - origin[0])
            needed_us = (angle - seen) / slope
            if abs(angle - seen) <= tolerance:
                return slope
            reads = self.screen.reads
            if abs(needed_us) > 2 * self.screen.coarse_us:
                key, sign = ("up", 1) if needed_us > 0 else ("down", -1)
                for _ in range(1000):  # hold: each repeat once the servo caught up with most of the lead
                    remaining = (angle - self.seen(joint)[1]) / slope
                    if remaining * sign <= 1.5 * self.screen.coarse_us:
                        break
                    await self.press_and_follow(joint, key)
            else:
                key = "right" if needed_us > 0 else "left"
                taps = int(round(abs(needed_us)))
                handled = self.screen.keys_handled
                for _ in range(taps):  # a quick run of taps
                    self.repeat(key)
                await wait_until(self.pilot, lambda: self.screen.keys_handled >= handled + taps, 10, "the taps")
            await self.rested(joint, reads)
        _, seen = self.seen(joint)
        assert abs(angle - seen) <= tolerance, f"{joint} stays at {seen:.2f} deg, wanted {angle:.2f}"
        return slope

    async def confirm(self, step: int) -> None:
        screen = self.screen
        await wait_until(self.pilot, lambda: screen.idle, 10, "the screen to be idle")
        await self.pilot.press("enter")
        await wait_until(self.pilot, lambda: screen.step > step or screen.error, 10, "the step to be confirmed")
        assert not screen.error, screen.error

    async def calibrate_joint(self, joint: str) -> dict[str, int]:
        screen = self.screen
        assert screen.joint == joint and screen.step == 0
        first, second = screen.draft.refs
        await self.go_expected(joint)
        slope = await self.learn_slope(joint)
        slope = await self.bring_to(joint, first.angle_deg, slope, 0.5)
        slope = await self.bring_to(joint, first.angle_deg, slope, abs(slope))  # as close as 1 us allows
        assert abs(self.seen(joint)[1] - first.angle_deg) <= 0.5
        await self.confirm(0)
        slope = await self.bring_to(joint, second.angle_deg, slope, abs(slope))
        assert abs(self.seen(joint)[1] - second.angle_deg) <= 0.5
        await self.confirm(1)
        spec = DEFAULT.joint(joint)
        near, far = sorted((spec.min_deg, spec.max_deg), key=lambda a: abs(a - second.angle_deg))
        ends = {}
        for step, end in ((2, near), (3, far)):
            slope = await self.bring_to(joint, end, slope, 1.0)
            ends[step] = self.seen(joint)[0]
            await self.confirm(step)
        # the test sweep starts at once; any key stops it
        await wait_until(self.pilot, lambda: screen.sweeping and self.app.engine.state.moving, 10, "the sweep")
        await self.pilot.press("space")
        await wait_until(self.pilot, lambda: not screen.sweeping and screen.step == 5, 5, "the sweep to stop")
        await wait_until(self.pilot, lambda: not self.app.engine.state.moving, 5, "the arm to stop")
        return {"low": min(ends.values()), "high": max(ends.values())}


async def open_screen(pilot, app) -> CalibrationScreen:
    await wait_until(pilot, lambda: app.engine_started and app.engine.state.link.up, 20, "the engine and link")
    await pilot.press("C")
    await wait_until(pilot, lambda: isinstance(app.screen, CalibrationScreen)
                     and app.screen.previous_windows is not None, 10, "the calibration screen")
    return app.screen


pytestmark = pytest.mark.timeout(900)


async def test_calibrating_every_joint_makes_commanded_angles_land(sim_arm_factory, console_env, tmp_path):
    arm = start_arm(sim_arm_factory, tmp_path)
    path = write_config(tmp_path)
    engine = Engine(load_config(path), port=arm.path, listen="off", interactive=False)
    app = ArmConsoleApp(engine, demo=False)
    ends: dict[str, dict[str, int]] = {}
    async with app.run_test(size=SIZE) as pilot:
        screen = await open_screen(pilot, app)
        operator = Operator(pilot, app, arm)
        for index, joint in enumerate(JOINTS):
            ends[joint] = await operator.calibrate_joint(joint)
            windows = await engine.board_limits()
            assert windows[operator.channel(joint)] == (ends[joint]["low"], ends[joint]["high"])  # board follows
            if index + 1 < len(JOINTS):
                await pilot.press("enter")  # next joint
                await wait_until(pilot, lambda j=JOINTS[index + 1]: screen.joint == j, 5, "the next joint")
        await pilot.press("ctrl+s")
        await wait_until(pilot, lambda: screen.result == "saved", 10, "the save")
    text = path.read_text()
    for comment in ("# my Lynx 6 on the desk", "# no microphone on this machine", "# kept beside the config",
                    "# to be measured"):
        assert comment in text
    assert len(list(tmp_path.glob("config.toml.bak-*"))) == 1
    check = subprocess.run([sys.executable, "-m", "console", "--config", str(path), "config", "--check"],
                           capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0, check.stdout + check.stderr

    # a new console on the saved config: every commanded angle lands within 1 deg of the physical angle
    config = load_config(path)
    engine = Engine(config, port=arm.path, listen="off", interactive=False)
    await engine.start()
    try:
        model = engine.model
        operator = Operator(None, None, arm)
        for joint in JOINTS:
            spec = model.joint(joint)
            assert (spec.servo.min_us, spec.servo.max_us) == (ends[joint]["low"], ends[joint]["high"])
            for fraction in (0.0, 0.25, 0.5, 0.75, 1.0):
                angle = spec.min_deg + fraction * (spec.max_deg - spec.min_deg)
                pulse = servo.angle_to_pulse(spec.servo, angle)
                assert await engine.hold_pulse(joint, pulse), _why_refused(engine, f"{joint} to {pulse} us")
                await asyncio.to_thread(_wait_for_output, arm, spec.channel, pulse)
                _, physical = operator.seen(joint)
                assert abs(physical - angle) <= 1.0, f"{joint} at {angle:.1f} deg is physically {physical:.2f}"
        # Every joint's sweep ended at its upper limit, which can put the fingertip below the table limit
        # (the limits are measured, so by a run's own margin): the joints shown are where the servos are, and
        # "go home" leaves that pose through the usual motion path, every joint at once.
        assert engine.state.joints == pytest.approx([spec.max_deg for spec in model.joints], abs=0.1)
        assert await engine.execute("go home"), _why_refused(engine, "go home")
        _, pulses, degrees = await asyncio.to_thread(_wait_for_all, arm, engine)
        for joint, home in zip(JOINTS, model.home):
            physical = CENTRE_DEG[joint] + degrees[model.joint(joint).channel]
            assert abs(physical - home) <= 1.0, f"{joint} home {home} is physically {physical:.2f}"
    finally:
        await engine.shutdown()


def _why_refused(engine: Engine, what: str) -> str:
    """What the engine said about a move that did not end held: its last refusal and errors."""
    errors = [e["message"] for e in engine.state.errors[-3:]]
    return f"{what}: refused {engine.state.last_rejection}, errors {errors}, link {engine.state.link}"


def _wait_for_output(arm, channel: int, pulse: int) -> None:
    from tests.helpers import wait_until as wait

    wait(lambda: arm.physical() and arm.physical()[1][channel] == pulse, 10, f"channel {channel} at {pulse}")


def _wait_for_all(arm, engine):
    from tests.helpers import wait_until as wait

    wanted = servo.joints_to_pulses(engine.model, list(engine.model.home))
    return wait(lambda: (p := arm.physical()) and p[1] == wanted and p, 10, f"the arm at home {wanted}")


async def test_cancel_leaves_the_file_and_the_boards_limits_as_they_were(sim_arm_factory, console_env, tmp_path):
    arm = start_arm(sim_arm_factory, tmp_path)
    path = write_config(tmp_path)
    before = path.read_bytes()
    engine = Engine(load_config(path), port=arm.path, listen="off", interactive=False)
    app = ArmConsoleApp(engine, demo=False)
    async with app.run_test(size=SIZE) as pilot:
        screen = await open_screen(pilot, app)
        limits_before = await engine.board_limits()
        operator = Operator(pilot, app, arm)
        ends = await operator.calibrate_joint("base")
        assert (await engine.board_limits())[0] == (ends["low"], ends["high"])  # narrowed meanwhile
        await pilot.press("escape")
        await wait_until(pilot, lambda: screen.result == "cancelled", 10, "the cancel")
        assert await engine.board_limits() == limits_before
    assert path.read_bytes() == before
    assert not list(tmp_path.glob("config.toml.bak-*"))


async def test_nothing_heard_is_executed_while_the_screen_is_open(sim_arm_factory, console_env, tmp_path):
    clip = next(c for c in demo_clips() if "open-the-gripper" in c.name)
    arm = start_arm(sim_arm_factory, tmp_path)
    engine = Engine(load_config(write_config(tmp_path)), port=arm.path, listen="off", interactive=False)
    app = ArmConsoleApp(engine, demo=False)
    rejected = []
    engine.subscribe(lambda e: rejected.append(e) if e.type == "rejected" else None)
    async with app.run_test(size=SIZE) as pilot:
        await open_screen(pilot, app)
        assert engine.state.voice_paused
        assert "voice paused" in VoicePanel().render_markup(engine.state, 60)
        assert await engine.play_wav(clip, realtime=False)
        await wait_until(pilot, lambda: any(e.data.get("source") == "voice" for e in rejected), 30, "a refusal")
        refusal = next(e for e in rejected if e.data.get("source") == "voice")
        assert "voice is paused" in refusal.data["reason"] and "calibration" in refusal.data["reason"]
        assert not engine.state.moving and engine.state.last_plan is None
        await pilot.press("escape")
        await wait_until(pilot, lambda: not isinstance(app.screen, CalibrationScreen), 10, "the screen to close")
        assert not engine.state.voice_paused


async def test_the_emergency_stop_works_on_the_calibration_screen(sim_arm_factory, console_env, tmp_path):
    arm = start_arm(sim_arm_factory, tmp_path)
    engine = Engine(load_config(write_config(tmp_path)), port=arm.path, listen="off", interactive=False)
    app = ArmConsoleApp(engine, demo=False)
    app.start_calibration = ["base"]  # as `armconsole calibrate --joint base` opens it
    async with app.run_test(size=SIZE) as pilot:
        await wait_until(pilot, lambda: isinstance(app.screen, CalibrationScreen)
                         and app.screen.previous_windows is not None, 20, "the calibration screen")
        screen = app.screen
        assert screen.joint_names == ["base"]
        operator = Operator(pilot, app, arm)
        await operator.go_expected("base")
        handled = screen.keys_handled
        for _ in range(5):
            operator.repeat("up")  # a held key: the servo is on its way
        await wait_until(pilot, lambda: screen.keys_handled >= handled + 5 and engine.state.moving, 10, "a move")
        await pilot.press("f12")
        await wait_until(pilot, lambda: engine.state.estopped and not engine.state.moving, 5, "the e-stop")
        held = await engine.board_pulse("base")
        await pilot.press("up")
        await wait_until(pilot, lambda: engine.state.last_rejection is not None, 5, "the refusal")
        assert await engine.board_pulse("base") == held  # nothing moves until resume
        assert isinstance(app.screen, CalibrationScreen)
