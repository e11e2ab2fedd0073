"""Shared pytest configuration. Fixtures live in ``tests/fixtures/`` modules, one per layer."""

pytest_plugins = [
    name
    for name in (
        "tests.fixtures.sim_arm",
        "tests.fixtures.audio",
        "tests.fixtures.app",
        "tests.fixtures.engine",
    )
    if __import__("importlib.util").util.find_spec(name) is not None
]
