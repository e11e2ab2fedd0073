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
