"""Session logs: every run of the console recorded as JSON lines, and played back read-only.

``format`` (pure: the line format, deltas, reading with bad lines counted), ``store`` (where the logs live,
rotation, the listing), ``recorder`` (the engine listener and its writer thread), ``audio`` (utterance WAVs
beside the log), ``apply`` (a recorded event -> the ArmState the panels render), ``replay`` (ReplayEngine: the
engine's read side fed from a log). Importing this package loads none of them: the engine imports only the
recorder, the CLI only what its command needs.
"""
