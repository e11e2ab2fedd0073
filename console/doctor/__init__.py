"""``armconsole doctor``: what is wrong, and what to do about it, in one command a new user can run.

Checks, in order: the serial port (exists, may be opened, nobody else holds it), the board behind it (answers
``VER``, at which baud, which protocol, which firmware version), real-time scheduling for the frame writer,
PortAudio and the microphone, the recognizer and voice profile, the config and the pose file. Each finding is
one line with one actionable fix.

Nothing here moves the arm (only ``VER`` and one binary STATUS_REQ are sent) and nothing hangs (every check
has a deadline). No Textual: the doctor must work where the TUI does not.

- ``console.doctor.findings``: ``Finding`` and the time-bounded runner of one check;
- ``console.doctor.port``, ``board``, ``timing``, ``voice``, ``files``: the checks;
- ``console.doctor.runner``: ``run_doctor(DoctorOptions) -> list[Finding]``, in order.
"""

from console.doctor.findings import Finding, all_ok
from console.doctor.runner import DoctorOptions, run_doctor

__all__ = ["DoctorOptions", "Finding", "all_ok", "run_doctor"]
