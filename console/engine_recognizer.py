"""Moved to ``console.engine.recognizer_process``; this name stays so existing imports keep working."""

from console.engine.recognizer_process import *  # noqa: F403
from console.engine.recognizer_process import __all__  # noqa: F401

if __name__ == "__main__":  # an engine started before the move still runs this name as its child
    main()  # noqa: F405
