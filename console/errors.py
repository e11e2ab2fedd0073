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


def one_line(text: str) -> str:
    """``text`` with every character that would break or hide a line escaped (newlines, U+2028, control
    characters): a message quotes what the user wrote, and what they wrote may be anything."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() or ch == " " else _escape(ch) for ch in text)


def _escape(ch: str) -> str:
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else (f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
