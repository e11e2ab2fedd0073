"""Shared pytest configuration. Fixtures live in ``tests/fixtures/`` modules, one per layer.

Each is listed plainly: a fixture module that moved or broke must fail the run, not quietly take its
fixtures (and every test that uses them) with it.
"""

pytest_plugins = [
    "tests.fixtures.sim_arm",
    "tests.fixtures.audio",
    "tests.fixtures.app",
    "tests.fixtures.engine",
]


import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _session_logs_in_tmp(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every engine run records a session log under $XDG_STATE_HOME: never in the developer's home. Tests
    that read the logs set XDG_STATE_HOME themselves (after this, so theirs wins)."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.getbasetemp() / "xdg-state"))
