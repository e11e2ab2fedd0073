"""Choose where the arm is: the simulated arm, or one of the serial ports this machine has."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

SIMULATED = "__sim__"


def serial_ports() -> list[tuple[str, str]]:
    """(device, description) of every serial port pyserial sees; empty when it sees none."""
    try:
        from serial.tools import list_ports
    except ImportError:
        return []
    return [(p.device, p.description or "") for p in sorted(list_ports.comports(), key=lambda p: p.device)]


class PortChooser(ModalScreen[str | None | bool]):
    """Dismisses with a device path, None for the simulated arm, or False when cancelled."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", show=True)]

    def compose(self) -> ComposeResult:
        options = [Option("Simulated arm (firmware/build/armsim on a pty)", id=SIMULATED)]
        options += [Option(f"{device}  {desc}", id=device) for device, desc in serial_ports()]
        with Vertical(id="dialog"):
            yield Static("[b]Connect to[/b]  (enter connects, escape cancels)")
            yield OptionList(*options, id="port-list")
            if len(options) == 1:
                yield Static("[$arm-muted]no serial ports found on this machine[/]")

    def on_mount(self) -> None:
        self.query_one(OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        choice = event.option.id
        self.dismiss(None if choice == SIMULATED else choice)

    def action_cancel(self) -> None:
        self.dismiss(False)
