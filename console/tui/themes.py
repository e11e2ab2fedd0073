"""Load the console's themes from ``themes/*.toml`` and the layout from ``themes/console.tcss``.

Why files rather than Python: a theme is data a user tweaks (colours for their
terminal, a projector, colour blindness), so it lives next to the stylesheet
as TOML with Textual's own Theme field names. Colours that carry meaning
(limits, e-stop, rejected, ...) are theme *variables*; the app declares their
defaults in ``get_theme_variable_defaults()`` because Textual refuses to start
when CSS names a variable that no theme defines.

Users can add themes: any ``*.toml`` in ``themes/`` or in
``$XDG_CONFIG_HOME/armconsole/themes/`` is registered under its ``name``.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tomllib
from pathlib import Path

from textual.theme import Theme

from console.errors import ConfigError

def _bundled_themes_dir() -> Path:
    """``themes/`` of a source checkout (and editable install), else where a wheel install put it.

    The product's layout keeps ``themes/`` at the top of the repository, outside the package, so a regular
    install ships it as data files under ``<prefix>/share/armconsole/themes`` (pyproject.toml).
    """
    checkout = Path(__file__).resolve().parents[2] / "themes"
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "armconsole" / "themes"


THEMES_DIR = _bundled_themes_dir()
STYLESHEET = THEMES_DIR / "console.tcss"
DEFAULT_THEME = "dark"

#: Meaningful colours used by the stylesheet and the panels' markup; a theme may override any of them.
VARIABLE_DEFAULTS: dict[str, str] = {
    "arm-ok": "#5fbf77",
    "arm-limit": "#e0b040",
    "arm-rejected": "#e05561",
    "arm-estop": "#ff3b3b",
    "arm-estop-text": "#ffffff",
    "arm-target": "#4f9fde",
    "arm-partial": "#8a94a6",
    "arm-muted": "#6b7686",
}

_THEME_FIELDS = {f.name for f in dataclasses.fields(Theme)}


def user_themes_dir() -> Path:
    base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "armconsole" / "themes"


def load_theme(path: Path) -> Theme:
    """One theme file -> a Textual Theme; a bad file names itself and the bad key."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"theme file {path}: {err}") from err
    unknown = sorted(set(data) - _THEME_FIELDS)
    if unknown:
        raise ConfigError(f"theme file {path}: unknown key(s) {', '.join(unknown)}")
    if "name" not in data or "primary" not in data:
        raise ConfigError(f"theme file {path}: 'name' and 'primary' are required")
    unknown_vars = sorted(set(data.get("variables", {})) - set(VARIABLE_DEFAULTS))
    if unknown_vars:
        raise ConfigError(
            f"theme file {path}: unknown variable(s) {', '.join(unknown_vars)}; "
            f"known: {', '.join(VARIABLE_DEFAULTS)}"
        )
    return Theme(**data)


def discover_themes(extra_dirs: tuple[Path, ...] = ()) -> list[Theme]:
    """Bundled themes first, then the user's (a user theme may replace a bundled one by name)."""
    themes = []
    for folder in (THEMES_DIR, user_themes_dir(), *extra_dirs):
        if folder.is_dir():
            themes.extend(load_theme(path) for path in sorted(folder.glob("*.toml")))
    return themes
