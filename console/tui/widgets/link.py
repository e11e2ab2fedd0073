"""Serial link panel: where the arm is, how healthy the wire is, and the round-trip time sparkline."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.markup import escape
from textual.widgets import Sparkline

from console.tui.widgets.panel import MarkupLine

STATE_STYLE = {"up": "$arm-ok", "degraded": "$arm-limit", "connecting": "$arm-limit",
               "disconnected": "$arm-rejected"}


def link_markup(link: Any) -> str:
    colour = STATE_STYLE.get(link.state, "$arm-muted")
    where = escape(str(link.port or "no port"))
    if link.simulated:
        where += " [$arm-muted](simulated arm)[/]"
    s = link.stats or {}

    def n(key: str) -> str:
        value = s.get(key)
        return "—" if value is None else f"{value}"

    def ms(key: str) -> str:
        value = s.get(key)
        return "—" if value is None else f"{value:.1f}"

    errors = sum(int(s.get(k) or 0) for k in ("crc_errors", "decode_errors", "timeouts"))
    return "\n".join([
        f"[{colour}]■ {escape(link.state)}[/] {where}",
        f"[$arm-muted]baud[/] {link.baud or '—'}  [$arm-muted]board[/] {escape(str(link.board or '—'))}",
        f"[$arm-muted]in[/] {n('bytes_in')}B/{n('frames_in')}f  [$arm-muted]out[/] {n('bytes_out')}B/"
        f"{n('frames_out')}f",
        f"[$arm-muted]ack[/] {n('acks')} [$arm-muted]nak[/] {n('naks')} [$arm-muted]retry[/] {n('retries')} "
        f"[$arm-muted]err[/] {'[$arm-rejected]' + str(errors) + '[/]' if errors else '0'}",
        f"[$arm-muted]rtt[/] {ms('rtt_last_ms')} ms [$arm-muted]p95[/] {ms('rtt_p95_ms')} ms "
        f"[$arm-muted]reconn[/] {n('reconnects')}",
    ])


class LinkPanel(Vertical):
    DEFAULT_CSS = """
    LinkPanel { height: auto; }
    LinkPanel > MarkupLine { height: 5; text-wrap: nowrap; text-overflow: ellipsis; }
    LinkPanel > Sparkline { height: 1; }
    """

    def __init__(self, *, id: str | None = "link") -> None:
        super().__init__(id=id, classes="panel")
        self.border_title = "Link"
        self._rtts: list[float] = []

    def compose(self) -> ComposeResult:
        yield MarkupLine("[$arm-muted]waiting for the engine…[/]", id="link-text")
        yield Sparkline([], id="rtt-sparkline")

    def show(self, state: Any) -> None:
        """Update the text and the sparkline only when they changed (statistics tick at 4 Hz)."""
        link = state.link
        self.query_one("#link-text", MarkupLine).set_markup(link_markup(link))
        rtts = list(link.rtt_ms) or list((link.stats or {}).get("rtt_history_ms", ()))
        if rtts != self._rtts:
            self._rtts = rtts
            sparkline = self.query_one("#rtt-sparkline", Sparkline)
            sparkline.data = rtts
            sparkline.display = len(rtts) > 1
        self.set_class(link.state not in ("up",), "link-down")
