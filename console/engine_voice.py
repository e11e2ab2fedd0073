"""Moved to ``console.engine.voice``; this name stays so existing imports keep working."""

from console.engine.voice import *  # noqa: F403
from console.engine.voice import __all__  # noqa: F401
