"""Text building blocks shared by the panels: limit bars, level meters, number formats.

Pure string functions (Textual content markup out) so they are easy to test and
the panels stay short. Colours are theme variables (``$arm-limit`` ...), never
literal colours, so every theme can restyle their meaning.
"""

from __future__ import annotations

from textual.markup import escape

#: Fraction of a joint's range near either end that is drawn in the limit colour.
NEAR_LIMIT = 0.05


def fraction(value: float, low: float, high: float) -> float:
    """Where value lies in [low, high], clamped to 0..1 (0.5 when the range is empty)."""
    if high <= low:
        return 0.5
    return min(1.0, max(0.0, (value - low) / (high - low)))


def limit_bar(value: float, target: float, low: float, high: float, width: int) -> str:
    """A bar across a joint's range: '●' the angle, '◇' the target, limit-coloured near the ends.

    The bar is the whole range [low, high]; the two end cells are the limits
    themselves, so a value pinned at a limit visibly sits on the bracket.
    """
    width = max(3, width)
    cells = ["─"] * width
    target_at = round(fraction(target, low, high) * (width - 1))
    value_at = round(fraction(value, low, high) * (width - 1))
    cells[target_at] = "◇"
    cells[value_at] = "●"
    near = fraction(value, low, high)
    colour = "$arm-limit" if near <= NEAR_LIMIT or near >= 1 - NEAR_LIMIT else "$arm-target"
    return f"[{colour}]{''.join(cells)}[/]"


#: The meter's colours: (level, loud, empty). Theme variables here; the terminal's ``train`` flow passes rich's.
METER_COLOURS = ("$arm-ok", "$arm-limit", "$arm-muted")
#: Louder than this is drawn in the loud colour: close to clipping.
METER_LOUD_DBFS = -6.0


def level_meter(dbfs: float, width: int, floor_db: float = -60.0,
                colours: tuple[str, str, str] = METER_COLOURS) -> str:
    """A microphone level meter from floor_db (empty) to 0 dBFS (full); loud input turns limit-coloured."""
    width = max(1, width)
    filled = round(fraction(dbfs, floor_db, 0.0) * width)
    level, loud, empty = colours
    return f"[{loud if dbfs > METER_LOUD_DBFS else level}]{'█' * filled}[/][{empty}]{'░' * (width - filled)}[/]"


def progress_bar(done: float, width: int) -> str:
    width = max(1, width)
    filled = round(min(1.0, max(0.0, done)) * width)
    return f"[$arm-target]{'█' * filled}[/][$arm-muted]{'░' * (width - filled)}[/]"


def signed(value: float | None, digits: int = 1, width: int = 6) -> str:
    if value is None:
        return "—".rjust(width)
    return f"{value:+.{digits}f}".rjust(width)


def slots_text(slots: dict | None) -> str:
    """Intent slots as ``key=value`` pairs, escaped for markup."""
    if not slots:
        return ""
    return escape(" ".join(f"{key}={value}" for key, value in slots.items()))
