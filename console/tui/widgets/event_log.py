"""The log of events and errors: one line per thing the operator should know about, newest last."""

from __future__ import annotations

from typing import Any

from textual.content import Content
from textual.markup import escape
from textual.widgets import RichLog

# Events that are state refreshes, not news: they update panels but would flood the log.
QUIET = frozenset({"frame", "state", "level", "progress", "link_stats"})


def describe(event: Any) -> str | None:
    """One markup line for an event, or None when it is not worth a log line."""
    d = event.data
    kind = event.type
    if kind in QUIET or (kind == "transcript" and d.get("kind") == "partial"):
        return None
    if kind == "transcript":
        return f"heard “{escape(str(d.get('text', '')))}” ({float(d.get('confidence', 0)):.2f})"
    if kind == "intent":
        slots = " ".join(f"{k}={v}" for k, v in (d.get("slots") or {}).items())
        return f"[$arm-ok]intent[/] {escape(str(d.get('name')))} {escape(slots)} ({escape(str(d.get('source', '')))})"
    if kind == "rejected":
        return (f"[$arm-rejected]rejected[/] “{escape(str(d.get('text', '')))}”: "
                f"{escape(str(d.get('reason', '')))}")
    if kind == "plan":
        return f"plan: {escape(str(d.get('description', '')))}"
    if kind == "estop":
        return f"[$arm-estop][b]E-STOP[/b][/] from {escape(str(d.get('source', '?')))}"
    if kind == "error":
        return f"[$arm-rejected]error[/] {escape(str(d.get('message', '')))}"
    if kind == "link":
        return f"link {escape(str(d.get('state', '')))} {escape(str(d.get('port') or ''))}"
    if kind == "link_fault":
        return f"[$arm-limit]link fault[/] {escape(str(d.get('kind', '')))}: {escape(str(d.get('detail', '')))}"
    if kind == "listening":
        reason = f" ({d.get('reason')})" if d.get("reason") and not d.get("available") else ""
        return f"listening {escape(str(d.get('mode')))}{escape(reason)}"
    if kind in ("stopped", "resume"):
        return f"{'stopped' if kind == 'stopped' else 'resumed'} by {escape(str(d.get('source', '?')))}"
    if kind == "confirm":
        return f"[$arm-limit]confirm?[/] {escape(str(d.get('reason', '')))}"
    if kind == "confirmed":
        return f"confirmed: {escape(str(d.get('answer', '')))} (by {escape(str(d.get('by', '?')))})"
    if kind == "reply":
        return f"[$arm-ok]reply[/] {escape(str(d.get('text', '')))}"
    if kind == "speed":
        return f"speed {d.get('percent')}%"
    if kind == "pose":
        return f"pose {escape(str(d.get('name')))} {escape(str(d.get('action', '')))}"
    if kind == "talk":
        return "talking…" if d.get("active") else "push-to-talk released"
    fields = " ".join(f"{k}={v}" for k, v in d.items() if k not in ("pulses_us", "stats"))
    return f"{escape(kind)} {escape(fields)}"


class EventLog(RichLog):
    def __init__(self, *, id: str | None = "log") -> None:
        super().__init__(id=id, classes="panel", max_lines=500, wrap=True, markup=False)
        self.border_title = "Log"
        self.t0: float | None = None
        self._link_state: str | None = None

    def add(self, event: Any) -> None:
        if event.type == "link":
            # link events also carry statistics; only a change of state is news
            if event.data.get("state") == self._link_state:
                return
            self._link_state = event.data.get("state")
        line = describe(event)
        if line is None:
            return
        if self.t0 is None:
            self.t0 = event.t
        stamp = f"[$arm-muted]{event.t - self.t0:7.2f}[/] "
        self.write(Content.from_markup(stamp + line))
