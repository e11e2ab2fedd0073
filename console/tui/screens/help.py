"""The help screen: every binding of the console with the key it has *now* (after config remaps), and what to say."""

from __future__ import annotations

from collections import defaultdict

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.content import Content
from textual.markup import escape
from textual.screen import Screen
from textual.widgets import Footer, Static

from console.tui.keymap import ALL_KEYS

#: Keys of the dialogs and the pose editor (not remappable: they live only on their own screens).
LOCAL_KEYS = (
    ("Pose editor", "ctrl+g", "go to the selected pose"),
    ("Pose editor", "ctrl+n", "save the arm's current pose under the name typed"),
    ("Pose editor", "ctrl+s", "save the edited values (checked against limits and reach first)"),
    ("Pose editor", "f2", "rename the selected pose to the name typed"),
    ("Pose editor", "f8", "delete the selected pose (asks first)"),
    ("Pose editor", "escape", "back to the console"),
    ("Voice training", "escape", "back to the console (accepted takes are kept: the next visit continues)"),
    ("Dialogs", "y / enter", "yes"),
    ("Dialogs", "n / escape", "no, close"),
    ("Command line", "up / down", "previous / next command"),
    ("Command line", "escape", "leave the command line (jog keys work again)"),
    ("Anywhere", "ctrl+p", "command palette: poses, connect, themes, demo, ..."),
)


def pretty_keys(keys: str) -> str:
    names = {"left_square_bracket": "[", "right_square_bracket": "]", "question_mark": "?",
             "colon": ":", "slash": "/", "minus": "-", "plus": "+", "equals_sign": "=", "full_stop": ".",
             "less_than_sign": "<", "greater_than_sign": ">"}
    return " / ".join(names.get(k.strip(), k.strip()) for k in keys.split(","))


def _literal(text: str) -> str:
    """Markup-escape text that may be a lone bracket key ("[" is a key name here, not a tag)."""
    return text.replace("\\", "\\\\").replace("[", "\\[")


#: The group of keys that act only in a replayed session (armconsole replay): listed only there.
REPLAY_GROUP = "Replay"


def help_markup(keymap: dict[str, str], phrases: dict[str, list[str]] | None = None, live: bool = False) -> str:
    """The help text: every key (``live``: without the replay keys, which do nothing in the live console)."""
    groups: dict[str, list[tuple[str, str, str]]] = defaultdict(list)
    for spec in ALL_KEYS:
        if live and spec.group == REPLAY_GROUP:
            continue
        groups[spec.group].append((pretty_keys(keymap.get(spec.id, spec.keys)), spec.explanation, spec.id))
    note = escape('(remap by id in the config: [tui.keys] id = "key")')
    lines = [f"[b]Keys[/b]  [$arm-muted]{note}[/]", ""]
    for group, rows in groups.items():
        lines.append(f"[b $accent]{escape(group)}[/]")
        lines.extend(f"  {_literal(k.ljust(18))} {_literal(d.ljust(52))} [$arm-muted]{i}[/]" for k, d, i in rows)
        lines.append("")
    lines.append("[b $accent]Other screens[/]")
    lines.extend(f"  {_literal(k.ljust(18))} [$arm-muted]{_literal(where)}:[/] {_literal(d)}" for where, k, d in LOCAL_KEYS)
    if phrases:
        lines += ["", "[b]Say[/b]  [$arm-muted](or type after :), for example; docs/voice-commands.md has them all[/]", ""]
        lines.extend(f"  {_literal(name.ljust(18))} {_literal(' / '.join(examples))}"
                     for name, examples in phrases.items())
    return "\n".join(lines)


class HelpScreen(Screen):
    BINDINGS = [Binding("escape,q,f1", "app.pop_screen", "Back", show=True)]

    def __init__(self, phrases: dict[str, list[str]] | None = None) -> None:
        super().__init__()
        self.phrases = phrases or {}

    def compose(self) -> ComposeResult:
        keymap = getattr(self.app, "keymap", {})
        with VerticalScroll(id="help"):
            live = getattr(getattr(self.app, "engine", None), "replay", None) is None
            yield Static(Content.from_markup(help_markup(keymap, self.phrases, live)), id="help-text")
        yield Footer()
