"""Moved to ``console.engine.recording``; this name stays so existing imports keep working."""

from console.engine.recording import *  # noqa: F403
from console.engine.recording import __all__  # noqa: F401
