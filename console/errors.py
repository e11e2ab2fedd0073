"""Errors that reach the user as one clear sentence, never as a traceback.

Anything the operator can fix (a bad config value, a missing model, a wrong
port) is raised as a ``UserError`` carrying the message to print and the exit
status; the CLI catches it at the top and prints ``armconsole: error: ...``.
"""


class UserError(Exception):
    """A problem the user can fix; ``str(err)`` says what is wrong and what to do."""

    exit_code: int = 1

    def __init__(self, message: str, exit_code: int | None = None) -> None:
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class ConfigError(UserError):
    """A config file that cannot be used: names the file, the key and what is expected."""
