"""Calibrate the servos: joint by joint, two reference positions, two end stops, a test sweep, then save.

The arithmetic is the pure core's (console/arm/calibration.py: ``CalibrationDraft``); the moves are the
engine's (``hold_pulse``: raw pulses through the same motion path, deadman and e-stop as jogging); the file
and the board's EEPROM limits are written by the engine too. This screen only collects the operator's keys
and shows what they did. Why it is built as it is:

- **Raw pulses**, because the angle is what is not known yet. Fine steps (1 us) and coarse steps (20 us; 10
  us while marking end stops, 5 us within 60 us of a previous limit), hold to repeat. The target never runs
  more than ``LEAD_US`` ahead of the servo, so letting go (the deadman halts when the repeats stop) stops
  within a few microseconds of where the operator saw the arm.
- **What is confirmed is what the board outputs** (its STATUS), asked when the operator presses enter.
- **One joint at a time, slowly, 500-2500 us only**, e-stop (ctrl+c, f12) works throughout; **nothing heard
  is executed** while the screen is open (``engine.voice_paused``; stop words still stop).
- **End stops narrow the board's limits** as soon as both are marked (only the calibrated channel changes),
  so the test sweep and everything after it cannot pass them. **Cancel** (escape) stores the board's
  previous limits again and leaves the config file as it was, byte for byte.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.markup import escape
from textual.screen import Screen
from textual.widgets import Footer, Static

from console.arm.calibration import CalibrationDraft, CalibrationError, board_windows, clamp_pulse, slow_near
from console.arm.model import JOINTS
from console.tui.jog import Deadman

if TYPE_CHECKING:
    from console.tui.app import ArmConsoleApp

FINE_US = 1
COARSE_US = 20
END_STOP_COARSE_US = 10
NEAR_LIMIT_US = 5
LEAD_US = 40
SLOW_SPEED_US_S = 50.0
SWEEP_SPEED_US_S = 200.0
PAUSE_REASON = "the calibration screen is open"
STEPS = ("reference 1", "reference 2", "end stop 1", "end stop 2", "sweep", "done")


def dial(angle_deg: float, width: int = 11, height: int = 5) -> list[str]:
    """A small drawing of a joint at ``angle_deg`` (0 to the right, counter-clockwise positive)."""
    grid = [[" "] * width for _ in range(height)]
    cx, cy = width // 2, height - 1 if 0 <= angle_deg % 360 <= 180 else 0
    grid[cy][cx] = "o"
    rad = math.radians(angle_deg)
    for i in range(1, 12):
        x = cx + round(i * 0.5 * math.cos(rad) * 2)
        y = cy - round(i * 0.5 * math.sin(rad))
        if 0 <= x < width and 0 <= y < height and (x, y) != (cx, cy):
            grid[y][x] = "*"
    return ["".join(row) for row in grid]


class CalibrationScreen(Screen):
    """``CalibrationScreen(joints=None)``: calibrate ``joints`` (default all, in JOINTS order)."""

    BINDINGS = [
        Binding("right", "nudge(1, 0)", "+1 us", show=True),
        Binding("left", "nudge(-1, 0)", "-1 us", show=True),
        Binding("up", "nudge(0, 1)", "+coarse", show=True),
        Binding("down", "nudge(0, -1)", "-coarse", show=True),
        Binding("g", "go_expected", "Go to expected", show=True),
        Binding("enter", "confirm", "Confirm", show=True),
        Binding("x", "skip", "Skip joint"),
        Binding("ctrl+s", "save", "Save", show=True),
        Binding("escape", "cancel", "Cancel", show=True),
    ]

    app: ArmConsoleApp

    def __init__(self, joints: list[str] | None = None) -> None:
        super().__init__(id="calibration")
        self.joint_names = list(joints or JOINTS)
        self.index = 0
        self.step = 0
        self.drafts: dict[str, CalibrationDraft] = {}
        self.done: list[str] = []  # joints with a complete calibration
        self.target: int | None = None  # the pulse asked for (raw, us)
        self.board_us: int | None = None  # the pulse the board reported last
        self.pending = 0  # moves asked for and not resolved yet
        self.sweeping = False
        self.sweep_plan: list[int] = []
        self.previous_windows: list[tuple[int, int]] | None = None  # the board's limits when the screen opened
        self.board_changed = False
        self.message = ""
        self.error = ""
        self.result = ""  # "saved" | "cancelled" once the screen ends (tests read it)
        self._deadman: Deadman | None = None
        self._shown: dict[str, str] = {}
        self.keys_handled = 0  # step keys handled (tests wait for their key to arrive)
        self.reads = 0  # board reads after a move came to rest (tests wait for the next one)

    # ----------------------------------------------------------------- set-up

    def compose(self) -> ComposeResult:
        with Vertical(id="calibration-body", classes="panel") as body:
            body.border_title = "Calibrate the servos"
            yield Static("", id="calibration-step")
            yield Static("", id="calibration-drawing")
            yield Static("", id="calibration-pulse")
            yield Static("", id="calibration-values")
            yield Static("", id="calibration-message")
        yield Footer()

    def on_mount(self) -> None:
        engine = self.app.engine
        engine.voice_paused(PAUSE_REASON)
        self._deadman = Deadman(self.app.set_timer, self._released)
        self._start_joint()
        self.set_interval(0.1, self._paint)
        self.run_worker(self._read_board_limits(), group="calibration-limits")

    def on_unmount(self) -> None:
        self.app.engine.voice_paused(None)

    async def _read_board_limits(self) -> None:
        self.previous_windows = await self.app.engine.board_limits()
        self._paint()

    @property
    def joint(self) -> str:
        return self.joint_names[self.index]

    @property
    def draft(self) -> CalibrationDraft:
        return self.drafts[self.joint]

    @property
    def idle(self) -> bool:
        """Nothing moving or asked for: what the board reports is where the servo stays (tests wait on it)."""
        state = self.app.engine.state
        return self.pending == 0 and not state.moving and not (self._deadman and self._deadman.holding)

    def _start_joint(self) -> None:
        model = self.app.engine.model
        self.drafts[self.joint] = CalibrationDraft.start(model, self.joint)
        self.step, self.error, self.sweeping = 0, "", False
        pulse = self.app.engine.state.pulses_us.get(self.joint, 0)
        self.target = int(pulse) if pulse else None
        self.message = f"{self.joint}: press g to go where the present calibration expects the first mark"
        self._paint()

    # ----------------------------------------------------------------- moving

    def _previous_limits(self) -> list[float]:
        cal = self.draft.previous.servo
        limits: list[float] = [cal.min_us, cal.max_us]
        if self.previous_windows is not None:
            limits += list(self.previous_windows[self.draft.previous.channel])
        return limits

    @property
    def coarse_us(self) -> int:
        """The coarse step now (what up / down move): smaller near a previous limit and at end stops."""
        return self._coarse()

    def _coarse(self) -> int:
        if self.target is not None and slow_near(self.target, self._previous_limits()):
            return NEAR_LIMIT_US
        return END_STOP_COARSE_US if self.step in (2, 3) else COARSE_US

    def _move_to(self, pulse: int, speed: float | None = None) -> None:
        self.target = clamp_pulse(pulse)
        if speed is None and slow_near(self.target, self._previous_limits()):
            speed = SLOW_SPEED_US_S
        future = self.app.engine.hold_pulse(self.joint, self.target, speed)
        self.pending += 1
        future.add_done_callback(self._moved)

    def _moved(self, future: Any) -> None:
        self.pending -= 1
        if self.pending == 0:
            self.run_worker(self._read_board(), group="calibration-board", exclusive=True)

    async def _read_board(self) -> None:
        pulse = await self.app.engine.board_pulse(self.joint)
        if self.pending == 0 and pulse:
            self.board_us = pulse
            self.reads += 1
            if self.sweeping and not self.app.engine.state.moving:
                self._sweep_next()
        self._paint()

    def action_nudge(self, fine: int, coarse: int) -> None:
        self.keys_handled += 1
        if self._stop_sweep() or self.step >= 4:
            return
        current = self.app.engine.state.pulses_us.get(self.joint) or self.target
        if current is None:
            self.message = "press g first: the servo has no pulse yet"
            self._paint()
            return
        base = self.target if self.target is not None else current
        wanted = base + fine * FINE_US + coarse * self._coarse()
        wanted = int(min(max(wanted, current - LEAD_US), current + LEAD_US))  # never far ahead of the servo
        self._deadman.pressed(f"nudge {fine} {coarse}")  # type: ignore[union-attr]
        self._move_to(wanted)

    def action_go_expected(self) -> None:
        if self._stop_sweep() or self.step >= 2:
            return
        self._move_to(self.draft.default_pulse(self.step))
        self.message = f"moving to {self.target} us, where the present calibration puts this mark"

    def _released(self) -> None:
        """The deadman: the key's repeats stopped. Halt, and take the board's pulse as the new start."""
        if self.app.engine.state.moving:
            self.app.engine.halt("keyboard")
        self.target = None
        self.run_worker(self._resync(), group="calibration-board", exclusive=True)

    async def _resync(self) -> None:
        pulse = await self.app.engine.board_pulse(self.joint)
        if pulse:
            self.board_us = self.target = pulse
            self.reads += 1
        self._paint()

    # ----------------------------------------------------------------- steps

    async def action_confirm(self) -> None:
        if self._stop_sweep() or not self.idle:
            return
        if self.step == 5:
            self._next_joint()
            return
        if self.step == 4:
            return
        pulse = await self.app.engine.board_pulse(self.joint)
        if not pulse:
            self.error = "the board did not say where the servo is (or its output is off): move it first"
            self._paint()
            return
        self.board_us = self.target = pulse
        try:
            if self.step < 2:
                self.draft.confirm_reference(self.step, pulse)
                if self.step == 1:
                    self.draft.servo_fit  # noqa: B018 - raises CalibrationError for unusable references
            else:
                self.draft.mark_end_stop(self.step - 2, pulse)
                if self.step == 3:
                    self.draft.limits  # noqa: B018 - raises when the end stops leave no travel
        except CalibrationError as err:
            self.error = str(err)
            if self.step < 2:
                self.draft.reference_us[self.step] = None
            else:
                self.draft.end_stop_us[self.step - 2] = None
            self._paint()
            return
        self.error = ""
        self.step += 1
        if self.step == 4:
            await self._store_limits()
            self._start_sweep()
        else:
            self.message = f"confirmed {pulse} us"
        self._paint()

    async def _store_limits(self) -> None:
        engine = self.app.engine
        if self.previous_windows is None:
            self.message = "this board keeps no pulse limits (SSC-32 or older firmware): the console's limits apply"
            return
        current = await engine.board_limits() or self.previous_windows
        windows = board_windows(engine.model, current, [self.draft.calibrated_spec()])
        try:
            stored = await engine.store_board_limits(windows)
        except CalibrationError as err:
            self.error = str(err)
            return
        self.board_changed = True
        channel = self.draft.previous.channel
        self.message = f"the board now keeps {self.joint} within {stored[channel][0]}-{stored[channel][1]} us"

    def _start_sweep(self) -> None:
        low, high = self.draft.sweep_pulses()
        self.sweep_plan = [low, high, (low + high) // 2]
        self.sweeping = True
        self.message += "; test sweep: any key stops it"
        self._sweep_next()

    def _sweep_next(self) -> None:
        if not self.sweep_plan:
            self._end_sweep("the sweep is done")
            return
        self._move_to(self.sweep_plan.pop(0), SWEEP_SPEED_US_S)

    def _end_sweep(self, why: str) -> None:
        self.sweeping = False
        self.step = 5
        self.message = f"{why}; enter: next joint, ctrl+s: save, escape: cancel"
        if self.joint not in self.done:
            self.done.append(self.joint)
        self._paint()

    def on_key(self, event: Any) -> None:
        if self._stop_sweep():  # any key stops the sweep (the e-stop keys act as well: App priority)
            event.stop()
            event.prevent_default()

    def _stop_sweep(self) -> bool:
        """Stop the test sweep if it runs (True: the key that asked was used up by that)."""
        if not self.sweeping:
            return False
        self.sweep_plan = []
        self.app.engine.halt("keyboard")
        self._end_sweep("sweep stopped")
        return True

    def action_skip(self) -> None:
        if not self._stop_sweep():
            self._next_joint()

    def _next_joint(self) -> None:
        if self.index + 1 < len(self.joint_names):
            self.index += 1
            self._start_joint()
        else:
            self.step = 5
            self.message = "every joint is done: ctrl+s saves, escape cancels"
            self._paint()

    # ----------------------------------------------------------------- save / cancel

    def action_save(self) -> None:
        if self._stop_sweep():
            return
        specs = [self.drafts[name].calibrated_spec() for name in self.done]
        if not specs:
            self.error = "nothing to save: no joint is calibrated yet"
            self._paint()
            return
        try:
            saved = self.app.engine.save_calibration(specs)
        except (CalibrationError, OSError) as err:
            self.error = str(err)
            self._paint()
            return
        self.result = "saved"
        self.app.notify(f"calibration saved to {saved['path']} (backup: {saved['backup'] or 'none'}); "
                        "restart the console to use it", timeout=10)
        self.app.pop_screen()

    async def action_cancel(self) -> None:
        if self._stop_sweep():
            return
        if self.board_changed and self.previous_windows is not None:
            try:
                await self.app.engine.store_board_limits(self.previous_windows)
            except CalibrationError as err:
                self.error = f"could not restore the board's limits: {err}"
                self._paint()
                return
        self.result = "cancelled"
        self.app.notify("calibration cancelled: the config file and the board's limits are as before", timeout=5)
        self.app.pop_screen()

    # ----------------------------------------------------------------- drawing

    def _paint(self) -> None:
        if not self.is_mounted or self.joint not in self.drafts:
            return
        draft = self.draft
        position = f"joint {self.index + 1}/{len(self.joint_names)}: [b]{self.joint}[/b], {STEPS[self.step]}"
        lines = [position, "[$arm-limit]voice paused: nothing heard is executed while calibrating[/]"]
        drawing: list[str] = []
        if self.step < 2:
            ref = draft.refs[self.step]
            lines.append(f"bring the {self.joint} to [b]{escape(ref.label)}[/b] ({ref.angle_deg:g} deg): "
                         f"{escape(ref.hint)}; then enter")
            drawing = dial(ref.angle_deg)
        elif self.step < 4:
            side = "one" if self.step == 2 else "the other"
            lines.append(f"move gently toward {side} mechanical end and stop at the last safe pulse; then enter")
        self._show("#calibration-step", "\n".join(lines))
        self._show("#calibration-drawing", escape("\n".join(drawing)))
        sent = self.app.engine.state.pulses_us.get(self.joint, 0)
        near = self.target is not None and slow_near(self.target, self._previous_limits())
        pulse = (f"target {self.target if self.target is not None else '-'} us, sent {sent or '-'} us, "
                 f"board {self.board_us or '-'} us; steps {FINE_US} / {self._coarse()} us"
                 + (" [$arm-limit](slow: near the previous limit)[/]" if near else ""))
        self._show("#calibration-pulse", pulse)
        self._show("#calibration-values", self._values_markup(draft))
        message = escape(self.message) + (f"\n[$arm-rejected]{escape(self.error)}[/]" if self.error else "")
        self._show("#calibration-message", message)

    def _show(self, selector: str, markup: str) -> None:
        """Update a line only when its text changed: a repaint (and a new layout) costs the loop time."""
        if self._shown.get(selector) != markup:
            self._shown[selector] = markup
            self.query_one(selector, Static).update(markup)

    def _values_markup(self, draft: CalibrationDraft) -> str:
        old = draft.previous
        refs = ", ".join(f"{r.label} {us if us is not None else '-'} us" for r, us in zip(draft.refs, draft.reference_us))
        ends = ", ".join(str(us) if us is not None else "-" for us in draft.end_stop_us)
        rows = [f"references: {escape(refs)}; end stops: {ends}"]
        try:
            fit, limits = draft.servo_fit, draft.limits
        except CalibrationError:
            fit, limits = None, None
        def show(name: str, new: Any, default: Any) -> str:
            return f"{name:<11} {new if new is not None else '-':>9}   (was {default})"
        rows.append(show("center_us", f"{fit.center_us:.1f}" if fit else None, f"{old.servo.center_us:g}"))
        rows.append(show("us_per_deg", f"{fit.us_per_deg:.3f}" if fit else None, f"{old.servo.us_per_deg:g}"))
        rows.append(show("direction", f"{fit.direction:+d}" if fit else None, f"{old.servo.direction:+d}"))
        rows.append(show("limits deg", f"{limits.min_deg:g}..{limits.max_deg:g}" if limits else None,
                         f"{old.min_deg:g}..{old.max_deg:g}"))
        rows.append(show("limits us", f"{limits.min_us}..{limits.max_us}" if limits else None,
                         f"{old.servo.min_us}..{old.servo.max_us}"))
        if self.done:
            rows.append(f"calibrated: {', '.join(self.done)}")
        return "\n".join(rows)
