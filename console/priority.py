"""Best-effort scheduling priority for the two jobs that must keep up with real time.

On a busy machine two parts of the console lose something a person notices when the kernel schedules them
late: the setpoint streamer (a frame sent late) and the speech decoder (audio piles up behind a decoder that
runs slower than the microphone, and what does not fit is dropped: the utterance is refused, or a stop word
is never heard). Each asks the kernel for a higher priority for its own thread (on Linux the nice value is
per thread, and threads it starts inherit it). That needs CAP_SYS_NICE (root, or a raised RLIMIT_NICE);
without it the thread keeps the normal priority, and the console works as before. Not real-time scheduling
for these threads: a real-time thread inside a terminal program (renders, decoding, Python's collector) is more
than a console should ask for.

The one exception is the frame writer (console/link/frame_writer.py), a process of its own that only sleeps
until a deadline and writes a few bytes. At nice -10 it still woke up to 15.8 ms late on a busy 2-vCPU host,
because the kernel's fair scheduler lets a woken task wait for a running one's slice; a SCHED_FIFO task
preempts every normal task at once. It asks for ``WRITER_RT_PRIORITY`` with ``enter_realtime`` (the writer has
its own copy of those few lines, since it imports nothing to start fast), under ``RLIMIT_RTTIME``: should it
ever spin instead of sleeping, the kernel ends it within ``RT_SPIN_LIMIT_US`` of CPU time, the console sees
the writer gone (the session is lost, the arm holds), and no other process is starved.

PURE: the standard library only.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading

#: The streamer: a frame every 20 ms that takes microseconds to send; it must never wait for the decoder.
STREAMER_NICE = -10
#: The decoder: about half a core while someone speaks, above ordinary work, below the streamer.
DECODER_NICE = -5
#: The frame writer: above every normal task, below the kernel's threaded interrupts (50), which include the
#: serial port's own: a writer that preempted its driver would only wait longer.
WRITER_RT_PRIORITY = 10
#: CPU time a real-time task may use without sleeping before the kernel ends it (it uses microseconds a frame).
RT_SPIN_LIMIT_US = 200_000


def raise_thread_priority(nice: int) -> bool:
    """Ask for ``nice`` for the calling thread; False when the kernel does not permit it (or not Linux)."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    except (OSError, AttributeError):
        return False
    return True


def enter_realtime(rt_priority: int = WRITER_RT_PRIORITY, spin_limit_us: int = RT_SPIN_LIMIT_US) -> bool:
    """Make the calling process SCHED_FIFO at ``rt_priority``, ended by the kernel if it runs ``spin_limit_us``
    without sleeping; False (and nothing changed but the limit) when not permitted or not Linux."""
    try:
        import resource

        resource.setrlimit(resource.RLIMIT_RTTIME, (spin_limit_us, spin_limit_us))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    except (OSError, AttributeError, ValueError, ImportError):
        return False
    return True


def realtime_permitted() -> bool:
    """Whether a process of this user may run the frame writer real-time: asked of a throwaway child, so the
    caller's own scheduling is untouched (``armconsole doctor`` reports it)."""
    code = f"import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({WRITER_RT_PRIORITY}))"
    try:
        child = subprocess.run([sys.executable, "-I", "-S", "-c", code], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return child.returncode == 0
