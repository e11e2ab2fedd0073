"""Voice panel: listening mode and voice profile, microphone level, the partial transcript as it forms, the
last final."""

from __future__ import annotations

from typing import Any

from textual.markup import escape

from console.tui.widgets.panel import StatePanel
from console.tui.widgets.render import level_meter

LISTENING_LABELS = {"on": "[$arm-ok]● listening[/]", "off": "[$arm-muted]○ not listening[/]",
                    "push_to_talk": "[$arm-target]◐ push-to-talk[/]"}


class VoicePanel(StatePanel):
    def __init__(self, *, id: str | None = "voice") -> None:
        super().__init__("Voice", id=id)

    def render_markup(self, state: Any, width: int) -> str:
        mode = LISTENING_LABELS.get(state.listening, escape(str(state.listening)))
        if not state.voice_available:
            mode = f"[$arm-muted]voice off: {escape(state.voice_reason)}[/]"
        else:
            mode += profile_markup(state)
        paused = getattr(state, "voice_paused", "")
        if paused:
            mode = f"[$arm-limit]voice paused: {escape(paused)}: nothing heard is executed[/]"
        level = f"{state.mic_level_dbfs:4.0f} dB" if state.mic_level_dbfs > -120 else "  — dB"
        meter_width = max(4, width - 9)
        partial = escape(state.partial_text) if state.partial_text else "[$arm-muted]…[/]"
        final = state.last_final
        if final:
            final_text = (f"[b]{escape(str(final.get('text', '')))}[/b] "
                          f"[$arm-muted]({float(final.get('confidence', 0.0)):.2f})[/]")
        else:
            final_text = "[$arm-muted]no command heard yet[/]"
        return "\n".join([
            mode,
            f"{level_meter(state.mic_level_dbfs, meter_width)} {level}",
            f"[$arm-muted]hearing[/] [$arm-partial][i]{partial}[/i][/]",
            f"[$arm-muted]heard[/]   {final_text}",
        ])


def profile_markup(state: Any) -> str:
    """The voice profile in use, or that the base model is used instead and why (the rest of the mode line:
    the panel cuts it at its width; the full message is in the log)."""
    problem = getattr(state, "voice_profile_problem", "")
    if problem:
        why = problem.removesuffix("; using the base model")
        return f"  [$arm-limit]base model[/] [$arm-muted]({escape(why)})[/]"
    name = getattr(state, "voice_profile", "")
    return f"  [$arm-muted]voice[/] [b]{escape(name)}[/b]" if name else ""
