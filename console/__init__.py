"""Voice-controlled console for the Lynxmotion Lynx 6 arm.

The package is layered (see docs/ARCHITECTURE.md): a pure core (``console.arm``,
``console.voice.grammar``/``intents``, ``console.link.protocol``/``ssc32``) that
imports neither textual, sounddevice, pyserial nor vosk; adapters around the
outside world; the engine that owns the tasks; and the TUI that only renders.
"""

__version__ = "0.1.0"
