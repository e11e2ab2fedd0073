"""Developer tools, not part of the console a user runs: ``python tools/<name>.py`` or ``python -m tools.<name>``."""
