"""Best-effort scheduling priority for the two jobs that must keep up with real time.

On a busy machine two parts of the console lose something a person notices when the kernel schedules them
late: the setpoint streamer (a frame sent late) and the speech decoder (audio piles up behind a decoder that
runs slower than the microphone, and what does not fit is dropped: the utterance is refused, or a stop word
is never heard). Each asks the kernel for a higher priority for its own thread (on Linux the nice value is
per thread, and threads it starts inherit it). That needs CAP_SYS_NICE (root, or a raised RLIMIT_NICE);
without it the thread keeps the normal priority, and the console works as before. Not real-time scheduling:
a real-time thread in a terminal program is more than a console should ask for.

PURE: the standard library only.
"""

from __future__ import annotations

import os
import threading

#: The streamer: a frame every 20 ms that takes microseconds to send; it must never wait for the decoder.
STREAMER_NICE = -10
#: The decoder: about half a core while someone speaks, above ordinary work, below the streamer.
DECODER_NICE = -5


def raise_thread_priority(nice: int) -> bool:
    """Ask for ``nice`` for the calling thread; False when the kernel does not permit it (or not Linux)."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    except (OSError, AttributeError):
        return False
    return True
