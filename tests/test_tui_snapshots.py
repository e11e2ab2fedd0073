"""Snapshot tests of the main screen and the pose editor (pytest-textual-snapshot).

Deterministic by construction: the engine is a real Engine that is never
started (no link, no voice, no timers of its own) and its state is a fixed
picture computed by the real core (console/tui/sample.py, via the
``frozen_engine`` fixture), the log lines have fixed times;
the terminal size is fixed and textual is pinned exactly in pyproject.toml.
Update after an intended change with ``pytest tests/test_tui_snapshots.py
--snapshot-update`` and review the SVGs in tests/__snapshots__/.
"""

from __future__ import annotations

import pytest

from console.tui.app import ArmConsoleApp
from console.tui.sample import SAMPLE_EVENTS


def frozen_app(engine, **kwargs) -> ArmConsoleApp:
    app = ArmConsoleApp(engine, start_engine=False, demo=False, **kwargs)
    for event in SAMPLE_EVENTS:  # log lines with fixed times
        app.engine_event(event)
    return app


def test_main_screen_80x24(snap_compare, frozen_engine):
    assert snap_compare(frozen_app(frozen_engine), terminal_size=(80, 24))


def test_main_screen_120x40(snap_compare, frozen_engine):
    assert snap_compare(frozen_app(frozen_engine), terminal_size=(120, 40))


def test_main_screen_estopped_high_contrast(snap_compare, frozen_engine):
    frozen_engine.state.estopped = True
    frozen_engine.state.moving = False
    assert snap_compare(frozen_app(frozen_engine, theme="high-contrast"), terminal_size=(80, 24))


def test_pose_editor(snap_compare, frozen_engine):
    assert snap_compare(frozen_app(frozen_engine), press=["p"], terminal_size=(80, 24))


@pytest.mark.parametrize("theme", ["light"])
def test_help_screen(snap_compare, frozen_engine, theme):
    assert snap_compare(frozen_app(frozen_engine, theme=theme), press=["f1"], terminal_size=(100, 40))
