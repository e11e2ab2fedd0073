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
preempts every normal task at once. The console sets it on the writer's process from outside
(``schedule_for_deadlines(pid)``: the writer imports nothing, to start fast): ``WRITER_RT_PRIORITY`` with
``enter_realtime``, under ``RLIMIT_RTTIME``: should it ever spin instead of sleeping, the kernel ends it within
``RT_SPIN_LIMIT_US`` of CPU time, the console sees the writer gone (the session is lost, the arm holds), and no
other process is starved. Where real-time is not permitted it gets the streamer's nice value instead.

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


def raise_thread_priority(nice: int, tid: int | None = None) -> bool:
    """Ask for ``nice`` for the calling thread (or thread ``tid``: a single-threaded child's is its pid); False
    when the kernel does not permit it (or not Linux)."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id() if tid is None else tid, nice)
    except (OSError, AttributeError):
        return False
    return True


def enter_realtime(pid: int = 0, rt_priority: int = WRITER_RT_PRIORITY,
                   spin_limit_us: int = RT_SPIN_LIMIT_US) -> bool:
    """Make process ``pid`` (0: the caller) SCHED_FIFO at ``rt_priority``, ended by the kernel if it runs
    ``spin_limit_us`` without sleeping; False (and nothing changed but the limit) when not permitted or not
    Linux."""
    try:
        import resource

        resource.prlimit(pid, resource.RLIMIT_RTTIME, (spin_limit_us, spin_limit_us))
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(rt_priority))
    except (OSError, AttributeError, ValueError, ImportError):
        return False
    return True


def schedule_for_deadlines(pid: int = 0) -> str:
    """Give process ``pid`` (0: the caller) the frame writer's scheduling, the best the kernel permits:
    "real-time", else "niced" (the streamer's nice value), else "normal"."""
    if enter_realtime(pid):
        return "real-time"
    if raise_thread_priority(STREAMER_NICE, pid or None):
        return "niced"
    return "normal"


def realtime_permitted() -> bool:
    """Whether a process of this user may run the frame writer real-time: tried on a throwaway child exactly as
    on the writer, so the caller's own scheduling is untouched (``armconsole doctor`` reports it)."""
    try:
        child = subprocess.Popen([sys.executable, "-I", "-S", "-c", "import sys; sys.stdin.read()"],
                                 stdin=subprocess.PIPE)
    except OSError:
        return False
    try:
        return enter_realtime(child.pid)
    finally:
        assert child.stdin is not None
        child.stdin.close()  # it reads to the end of its input, then exits
        child.wait()
