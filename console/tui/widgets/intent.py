"""Intent panel: what the console understood, whether it accepted it, and what the planner made of it."""

from __future__ import annotations

from typing import Any

from textual.markup import escape

from console.tui.widgets.panel import StatePanel
from console.tui.widgets.render import progress_bar, slots_text


class IntentPanel(StatePanel):
    def __init__(self, *, id: str | None = "intent") -> None:
        super().__init__("Intent", id=id)
        self.latest = ""  # "intent" or "rejected": whichever event came last is the verdict shown
        self.replied = False  # the latest command was a question: its answer replaces the plan line

    def note(self, event: Any) -> None:
        if event.type in ("intent", "rejected"):
            self.latest = event.type
            self.replied = False
        elif event.type == "reply":
            self.replied = True

    def render_markup(self, state: Any, width: int) -> str:
        intent, rejection = state.last_intent, state.last_rejection
        if rejection and (self.latest == "rejected" or not intent):
            verdict = (f"[$arm-rejected]✗ rejected[/] “{escape(str(rejection.get('text', '')))}”\n"
                       f"[$arm-rejected]{escape(str(rejection.get('reason', '')))}[/]")
        elif intent:
            confidence = intent.get("confidence")
            how = escape(str(intent.get("source", "")))
            if isinstance(confidence, (int, float)) and intent.get("source") == "voice":
                how += f" {confidence:.2f}"
            verdict = (f"[$arm-ok]✓[/] [b]{escape(str(intent.get('name', '')))}[/b] [$arm-muted]{how}[/]\n"
                       f"  {slots_text(intent.get('slots')) or '[$arm-muted](no slots)[/]'}")
        else:
            verdict = "[$arm-muted]no command yet: speak, or press : and type one[/]\n"
        plan = state.last_plan
        plan_text = escape(str(plan.get("description", ""))) if plan else "[$arm-muted]—[/]"
        if self.replied and state.last_reply:
            return "\n".join([verdict, f"[$arm-ok]reply[/] {escape(str(state.last_reply.get('text', '')))}", ""])
        progress = state.progress
        if progress and state.moving:
            label = escape(str(progress.get("label", "")))
            bar = progress_bar(float(progress.get("fraction", 0.0)), max(4, width - len(label) - 12))
            progress_text = f"{bar} {label}"
        else:
            progress_text = "[$arm-muted]idle[/]" if not state.moving else "moving"
        return "\n".join([verdict, f"[$arm-muted]plan[/] {plan_text}", progress_text])
