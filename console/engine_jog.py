"""Moved to ``console.engine.jog``; this name stays so existing imports keep working."""

from console.engine.jog import *  # noqa: F403
from console.engine.jog import __all__  # noqa: F401
