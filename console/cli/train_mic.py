"""``armconsole train NAME`` without ``--from``: enrollment through the microphone, in the terminal.

Prompt by prompt: the sentence, a level meter while the person speaks (in a terminal; plain lines when the
output is a pipe, so scripts and tests can follow it), the verdict of the checks. A rejected take says why
and the prompt is asked again; after ``MAX_TRIES`` rejections it is left for the next run. Accepted takes
are kept at once (console/voice/enrollment_session.py), so Ctrl-C loses nothing: running the command again
continues at the first missing prompt. When every prompt was asked and enough takes are accepted, the
profile is built with the same code as ``train NAME --from DIR``.

Lines a script can wait for (one each, flushed): ``pNN  i of N  say: TEXT``, ``  listening``,
``  ok`` or ``  rejected: REASON``, and at the end the profile line of ``train --from``.
"""

from __future__ import annotations

import argparse
import asyncio
from typing import Any

from console.errors import UserError

METER_WIDTH = 30


def meter_text(dbfs: float, speaking: bool, width: int = METER_WIDTH) -> str:
    """The TUI's level meter in rich's colours: -60 dBFS empty, 0 dBFS full, red near clipping."""
    from console.tui.widgets.render import level_meter

    state = "speech" if speaking else "listening"
    return f"  {level_meter(dbfs, width, colours=('green', 'red', 'dim'))} {dbfs:4.0f} dB  {state}"


def record(args: argparse.Namespace, grammar: Any) -> int:
    """Run the flow; the exit code of ``train`` (0 profile written, 1 too few takes, 130 interrupted)."""
    from rich.console import Console

    from console.voice.enrollment_session import TrainingSession

    session = TrainingSession.open(args.name, grammar, args.count, restart=args.restart)
    out = Console(highlight=False, soft_wrap=True)
    try:
        return asyncio.run(_run(args, session, out))
    except KeyboardInterrupt:
        _interrupted(session, out)
        return 130


async def _run(args: argparse.Namespace, session: Any, out: Any) -> int:
    from console.voice import enrollment
    from console.voice.audio import MicrophoneSource
    from console.voice.enrollment_session import MAX_TRIES, TakeRecorder

    total = len(session.prompts)
    if session.started:
        out.print(f"continuing {session.name!r}: {len(session.accepted())} of {total} takes kept in "
                  f"{session.directory}")
    await asyncio.to_thread(session.prepare)
    recorder = TakeRecorder(MicrophoneSource(_device(args)))
    try:
        try:
            await recorder.open()
        except UserError as err:
            raise UserError(f"microphone: {err}") from None
        skipped = 0
        for prompt in session.remaining():
            for attempt in range(1, MAX_TRIES + 1):
                out.print(f"{prompt.id}  {session.position(prompt)} of {total}  say: [b]{prompt.text}[/b]")
                samples = await _take(recorder, args, out)
                take = await asyncio.to_thread(session.record, prompt, samples, recorder.lost_audio)
                if take.reason is None:
                    out.print("  [green]ok[/]")
                    break
                again = "say it again" if attempt < MAX_TRIES else "left for the next run"
                if take.unheard is not None and attempt == MAX_TRIES:
                    again += " (its last take is heard again once the model has learned your voice)"
                out.print(f"  [red]rejected:[/] {take.reason}; {again}")
            else:
                skipped += 1
    finally:
        recorder.close()
    if not session.enough:
        out.print(f"{len(session.accepted())} of {total} takes accepted, a profile needs at least "
                  f"{enrollment.MIN_USABLE}: run `armconsole train {session.name}` again to record the rest")
        return 1
    out.print(f"building voice profile {session.name!r} from {len(session.accepted())} takes"
              + (f" ({skipped} prompt(s) left out)" if skipped else "") + " ...")
    report = await asyncio.to_thread(session.build, args.add)
    out.print(f"voice profile {report.profile!r}: {report.used} recording(s) used, {len(report.rejected)} "
              f"rejected, built in {report.seconds:.1f} s -> {report.path}")
    out.print(f"use it with `armconsole run --profile {report.profile}` or [voice] profile = \"{report.profile}\"",
              markup=False)
    return 0


async def _take(recorder: Any, args: argparse.Namespace, out: Any) -> Any:
    """One take, with a live level meter in a terminal, a ``listening`` line otherwise."""
    if not out.is_terminal:
        out.print("  listening")
        return await recorder.take(no_speech_s=args.timeout)
    from rich.live import Live
    from rich.text import Text

    with Live(Text.from_markup(meter_text(-120.0, False)), console=out, transient=True,
              refresh_per_second=15) as live:
        def level(dbfs: float, speaking: bool) -> None:
            live.update(Text.from_markup(meter_text(dbfs, speaking)))

        return await recorder.take(level, no_speech_s=args.timeout)


def _interrupted(session: Any, out: Any) -> None:
    kept = len(session.accepted())
    remaining = session.remaining()
    where = f", continuing at {remaining[0].id}" if remaining else ""
    out.print(f"\nstopped: {kept} of {len(session.prompts)} takes kept in {session.directory}; run "
              f"`armconsole train {session.name}` again to continue{where}", markup=False)


def _device(args: argparse.Namespace) -> Any:
    if args.device is not None:
        return args.device
    from console.config import load_config

    device = load_config(args.config).voice.device
    return device if device not in ("", "default", None) else None


def check_interactive_args(args: argparse.Namespace) -> None:
    if args.json:
        raise UserError("--json goes with --from DIR (recording from the microphone is interactive)")
    if args.timeout <= 0:
        raise UserError(f"--timeout must be more than 0 seconds (got {args.timeout})")
