"""The pose editor: list, save the current pose, rename, delete, edit values, go to a pose.

Edited values are checked before they are saved, by the core's safety checks
through the engine (``ArmConsoleApp.check_pose``): joint limits, the table,
reachability. This screen parses numbers and shows the verdict; it never
decides what is safe.

Keys are control/function keys so they work while a number field has focus.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.content import Content
from textual.markup import escape
from textual.screen import Screen
from textual.widgets import Footer, Input, Label, OptionList, Static
from textual.widgets.option_list import Option

from console.tui.screens.confirm import ConfirmScreen

if TYPE_CHECKING:
    from console.tui.app import ArmConsoleApp


class PoseEditor(Screen):
    BINDINGS = [
        Binding("ctrl+g", "goto", "Go to", show=True),
        Binding("ctrl+n", "save_current", "Save current", show=True),
        Binding("ctrl+s", "save_values", "Save values", show=True),
        Binding("f2", "rename", "Rename", show=True),
        Binding("f8", "delete", "Delete", show=True),
        Binding("escape", "app.pop_screen", "Back", show=True),
    ]

    app: ArmConsoleApp

    def compose(self) -> ComposeResult:
        limits = self.app.joint_limits()
        with Horizontal(id="pose-body"):
            with Vertical(id="pose-left", classes="panel") as left:
                left.border_title = "Poses"
                yield OptionList(id="pose-list")
            with Vertical(id="pose-right", classes="panel") as right:
                right.border_title = "Edit"
                with Horizontal(classes="pose-row"):
                    yield Label("name", classes="pose-label")
                    yield Input(placeholder="pose name", id="pose-name")
                for name, low, high in limits:
                    with Horizontal(classes="pose-row"):
                        yield Label(f"{name} [{low:g}..{high:g}]", classes="pose-label")
                        yield Input(id=f"pose-{name}", type="number", classes="pose-value")
                yield Static("", id="pose-message")
        yield Footer()

    def on_mount(self) -> None:
        self.reload()
        self.fill_values(self.app.engine.state.joints)
        self.query_one("#pose-list", OptionList).focus()

    # ----------------------------------------------------------------- list and fields

    @property
    def store(self) -> Any:
        return self.app.engine.poses

    def reload(self, select: str | None = None) -> None:
        names = list(self.store.names()) if self.store is not None else []
        pose_list = self.query_one("#pose-list", OptionList)
        pose_list.clear_options()
        pose_list.add_options([Option(name, id=name) for name in names])
        if select in names:
            pose_list.highlighted = names.index(select)
        elif names:
            pose_list.highlighted = 0

    def selected(self) -> str | None:
        pose_list = self.query_one("#pose-list", OptionList)
        if pose_list.highlighted is None or pose_list.option_count == 0:
            return None
        return pose_list.get_option_at_index(pose_list.highlighted).id

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        name = event.option.id
        if name and self.store is not None:
            self.query_one("#pose-name", Input).value = name
            self.fill_values(self.store.get(name))

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.action_goto()

    def fill_values(self, joints: Any) -> None:
        for (name, _, _), value in zip(self.app.joint_limits(), joints):
            self.query_one(f"#pose-{name}", Input).value = f"{float(value):.1f}"

    def typed_name(self) -> str:
        return self.query_one("#pose-name", Input).value.strip()

    def typed_values(self) -> list[float] | None:
        values = []
        for name, _, _ in self.app.joint_limits():
            text = self.query_one(f"#pose-{name}", Input).value.strip()
            try:
                values.append(float(text))
            except ValueError:
                self.say(f"{name}: '{text}' is not a number of degrees", error=True)
                return None
        return values

    def say(self, message: str, *, error: bool = False) -> None:
        colour = "$arm-rejected" if error else "$arm-ok"
        self.query_one("#pose-message", Static).update(Content.from_markup(f"[{colour}]{escape(message)}[/]"))

    def _need_name(self) -> str | None:
        name = self.typed_name()
        if not name:
            self.say("type a pose name first", error=True)
            self.query_one("#pose-name", Input).focus()
            return None
        return name

    # ----------------------------------------------------------------- actions

    def action_goto(self) -> None:
        name = self.selected()
        if name is None:
            self.say("no pose selected", error=True)
            return
        self.app.engine.goto_pose(name)
        self.say(f"going to {name}")

    def action_save_current(self) -> None:
        name = self._need_name()
        if name and self.app.engine.save_pose(name):
            self.reload(select=name)
            self.say(f"saved the current pose as {name}")
        elif name:
            self.say(self.app.last_rejection_reason() or f"could not save {name}", error=True)

    def action_save_values(self) -> None:
        name = self._need_name()
        values = self.typed_values() if name else None
        if name is None or values is None:
            return
        problems = self.app.check_pose(values)
        if problems:
            self.say("not saved: " + "; ".join(problems), error=True)
            return
        try:
            self.store.save(name, values)
        except Exception as err:  # noqa: BLE001 - UserError from the store: show it, keep the fields
            self.say(f"not saved: {err}", error=True)
            return
        self.reload(select=name)
        self.say(f"saved {name}")

    def action_rename(self) -> None:
        old, new = self.selected(), self._need_name()
        if old is None or new is None or old == new:
            if old is None:
                self.say("no pose selected", error=True)
            return
        try:
            self.store.rename(old, new)
        except Exception as err:  # noqa: BLE001
            self.say(f"not renamed: {err}", error=True)
            return
        self.reload(select=new)
        self.say(f"renamed {old} to {new}")

    def action_delete(self) -> None:
        name = self.selected()
        if name is None:
            self.say("no pose selected", error=True)
            return

        def answered(yes: bool | None) -> None:
            if not yes:
                return
            try:
                self.store.delete(name)
            except Exception as err:  # noqa: BLE001
                self.say(f"not deleted: {err}", error=True)
                return
            self.reload()
            self.say(f"deleted {name}")

        self.app.push_screen(ConfirmScreen(f"Delete the pose '{name}'?", watch_engine=False), answered)
