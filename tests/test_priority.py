"""The two real-time jobs ask the kernel for their priority (console/priority.py), and only for their own
thread.

Why it matters, from a load run: under two busy processes `listen` decoded slower than the microphone, its
queue overflowed (20-80 blocks dropped per run) and "move the elbow up ten degrees" was refused as audio
lost: some take in 8 of 10 runs, all three takes in 6. At the decoder's priority nothing was dropped in 6. Raising a priority
needs CAP_SYS_NICE (root, as in CI); without it the calls report False and change nothing, which is checked
instead.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

from console import priority
from console.voice.recognizer_process import RecognizerProcess
from console.voice.listening import decoder_thread


def permitted() -> bool:
    """Whether this process may lower a nice value (the test asks in a thread of its own)."""
    got: list[bool] = []
    thread = threading.Thread(target=lambda: got.append(priority.raise_thread_priority(-1)))
    thread.start()
    thread.join()
    return got[0]


def realtime_possible() -> bool:
    """Whether a process here may enter SCHED_FIFO at the writer's priority: asked of a bare child with no
    console code in it, so the oracle is independent of what it checks (a kernel may refuse even root, where
    a cgroup has no real-time budget)."""
    code = f"import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({priority.WRITER_RT_PRIORITY}))"
    return subprocess.run([sys.executable, "-I", "-S", "-c", code], capture_output=True).returncode == 0


def nice_of(tid: int, pid: int | None = None) -> int:
    """Field 19 of /proc/PID/task/TID/stat: the thread's nice value."""
    path = f"/proc/{pid or os.getpid()}/task/{tid}/stat"
    with open(path) as stat:
        return int(stat.read().rsplit(")", 1)[1].split()[16])


def test_a_listener_decodes_at_the_decoders_priority_and_the_callers_thread_keeps_its_own() -> None:
    before = nice_of(threading.get_native_id())
    decoder = decoder_thread()
    try:
        nice = decoder.submit(lambda: nice_of(threading.get_native_id())).result(timeout=10)
    finally:
        decoder.shutdown()
    assert nice == (priority.DECODER_NICE if permitted() else before)
    assert nice_of(threading.get_native_id()) == before  # the caller's thread is untouched


def test_the_recognizer_process_decodes_at_the_decoders_priority() -> None:
    process = RecognizerProcess("pocketsphinx", [], None)
    process.start()
    try:
        pid = process.pid
        assert pid is not None
        # the child decodes on its main thread, whose thread id is the process id
        assert nice_of(pid, pid) == (priority.DECODER_NICE if permitted() else nice_of(threading.get_native_id()))
    finally:
        process.close()


def test_a_real_time_process_that_never_sleeps_is_ended_by_the_kernel() -> None:
    """The frame writer's safety belt: a SCHED_FIFO task that spins (a bug) must not hold a core for ever."""
    spin = "import sys\nfrom console import priority\nif not priority.enter_realtime(): sys.exit(3)\nwhile True: pass"
    ended = subprocess.run([sys.executable, "-c", spin], timeout=60)
    assert ended.returncode == (-signal.SIGKILL if realtime_possible() else 3)  # soft limit = hard limit: SIGKILL
