"""The key table of console/keys.py as Textual bindings (the table and its rules are plain data there)."""

from __future__ import annotations

from dataclasses import dataclass, fields

from textual.binding import Binding

from console import keys
from console.keys import JOG_KEYS, JOINTS, KEY_IDS, keymap_from_config

__all__ = ["ALL_KEYS", "APP_KEYS", "JOG_KEYS", "JOINTS", "KEY_IDS", "MAIN_KEYS", "KeySpec", "app_bindings",
           "keymap_from_config", "main_bindings"]


@dataclass(frozen=True)
class KeySpec(keys.KeySpec):
    """One remappable binding (see console.keys), plus the Textual binding it becomes."""

    def binding(self) -> Binding:
        return Binding(
            self.keys,
            self.action,
            self.description,
            show=self.show,
            priority=self.priority,
            id=self.id,
        )


def _tui(spec: keys.KeySpec) -> KeySpec:
    return KeySpec(**{f.name: getattr(spec, f.name) for f in fields(spec)})


APP_KEYS: tuple[KeySpec, ...] = tuple(map(_tui, keys.APP_KEYS))
MAIN_KEYS: tuple[KeySpec, ...] = tuple(map(_tui, keys.MAIN_KEYS))
ALL_KEYS: tuple[KeySpec, ...] = APP_KEYS + MAIN_KEYS


def app_bindings() -> list[Binding]:
    return [spec.binding() for spec in APP_KEYS]


def main_bindings() -> list[Binding]:
    return [spec.binding() for spec in MAIN_KEYS]
