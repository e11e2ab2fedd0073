"""Developer tools, not part of the console a user runs.

Run them as ``python tools/<name>.py`` or ``python -m tools.<name>`` from the repository's top.
"""
