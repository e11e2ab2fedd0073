"""What one doctor check found, and the guard that keeps a check from hanging the whole run.

A new user runs ``armconsole doctor`` because something is wrong; a doctor that itself hangs on a dead USB
adapter, or dies with a traceback, is the worst answer. So every check runs through ``bounded``: in a thread
of its own with a deadline, any exception turned into a failed finding that says what happened.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from console.errors import UserError, one_line

#: Every status a finding can have. ``info`` is fine (ok) but worth saying; ``skip`` was not checked
#: because a check it depends on failed (it is not ok, but the failure is the one above it).
STATUSES = ("ok", "info", "fail", "skip")


@dataclass(frozen=True)
class Finding:
    """One line of the doctor's report: the check's name, whether it passed, what was seen, what to do."""

    check: str
    ok: bool
    detail: str
    fix: str = ""
    status: str = "ok"

    def to_json(self) -> dict[str, Any]:
        """``{check, ok, detail, fix}`` (the documented shape) plus ``status``."""
        return {"check": self.check, "ok": self.ok, "detail": self.detail, "fix": self.fix, "status": self.status}

    def lines(self) -> list[str]:
        """What the text report prints: ``FAIL  check: detail`` and, indented, the fix."""
        head = f"{self.status.upper() if self.status == 'fail' else self.status:<5} {self.check}: {one_line(self.detail)}"
        return [head] + ([f"      fix: {one_line(self.fix)}"] if self.fix else [])


def passed(check: str, detail: str) -> Finding:
    return Finding(check, True, detail)


def info(check: str, detail: str, fix: str = "") -> Finding:
    """Fine for a run, but the user should know (the simulated arm will be used, a better setting exists)."""
    return Finding(check, True, detail, fix, "info")


def failed(check: str, detail: str, fix: str) -> Finding:
    return Finding(check, False, detail, fix, "fail")


def skipped(check: str, because: str) -> Finding:
    return Finding(check, False, f"not checked: {because}", "", "skip")


def all_ok(findings: list[Finding]) -> bool:
    """Everything a run needs is fine: no finding failed (a skip only follows a failure)."""
    return all(f.ok for f in findings)


def bounded(check: str, timeout_s: float, job: Callable[[], Any], *, on_timeout: str,
            on_error: str | None = None) -> Any:
    """``job()``'s result, run in a daemon thread for at most ``timeout_s``.

    A job that does not finish in time is left behind (a daemon thread dies with the process) and a failed
    finding says so with ``on_timeout`` as the fix; a ``UserError`` becomes a failed finding with its own
    sentence (and ``on_error``, else ``on_timeout``, as the fix), any other exception one naming it (a bug,
    but the report goes on).
    """
    result: list[Any] = []
    error: list[BaseException] = []

    def run() -> None:
        try:
            result.append(job())
        except BaseException as exc:  # noqa: BLE001 - reported as a finding, never raised
            error.append(exc)

    worker = threading.Thread(target=run, name=f"doctor-{check}", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        return failed(check, f"no result within {timeout_s:g} s", on_timeout)
    if error:
        exc = error[0]
        if isinstance(exc, UserError):
            return failed(check, str(exc), on_error or on_timeout)
        return failed(check, f"the check itself failed: {type(exc).__name__}: {exc}",
                      "please report this as a bug, with the line above")
    return result[0]
