"""Whether streamed frames can leave on time: the frame writer's real-time scheduling (console/priority.py).

Not a failure when it is missing: the arm moves as before, with frames up to a few milliseconds late on a
busy machine (docs/engine.md, "The writer as a real-time task"). But a user running the console on a real arm
as themselves, not root, never has it unless they ask for it, and this line is where they learn how.
"""

from __future__ import annotations

from console import priority
from console.doctor.findings import Finding, info, passed

CHECK = "frame timing"
#: One line for /etc/security/limits.d: the group that may open the port may also run the writer real-time.
LIMITS_LINE = f"@dialout - rtprio {priority.WRITER_RT_PRIORITY}"


def timing_finding() -> Finding:
    if priority.realtime_permitted():
        return passed(CHECK, "real-time scheduling permitted: streamed frames leave within a fraction of a "
                             "millisecond of their deadline")
    return info(CHECK, "real-time scheduling not permitted: streamed frames may leave a few ms late on a busy "
                       "machine",
                f"add the line `{LIMITS_LINE}` to /etc/security/limits.d/armconsole.conf, then log out and in "
                "again")
