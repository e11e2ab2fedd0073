"""The Textual terminal UI: ``ArmConsoleApp(engine)`` in app.py renders the engine's ArmState and sends
user actions to the engine; it computes nothing about the arm. See docs/console.md."""
