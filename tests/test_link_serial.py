"""ArmLink against the real simulated arm (firmware/build/armsim) over a real pty.

Nothing here is mocked: the bytes go through pyserial, a Linux pty and the firmware's C core, and the
pulses are read back through the firmware's own STATUS reply (and its --debug pulse trace).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import tempfile
import time

import pytest

from console.errors import UserError
from console.link.serial_link import ArmLink, LinkState
from tests.helpers import as_nobody, wait_until_async
from tests.link_helpers import frames_pass, status_when, trace_shows
from tests.link_helpers import running_link as running

pytestmark = pytest.mark.timeout(60)

A = [1000, 1200, 1400, 1600, 1800, 2000]
B = [2000, 1800, 1600, 1400, 1200, 1000]


def between(a: list[int], b: list[int], pulses) -> bool:
    """Every channel strictly between its ``a`` and ``b`` values: the arm is (or stopped) mid-move."""
    return all(min(x, y) < p < max(x, y) for x, y, p in zip(a, b, pulses))


async def test_targets_arrive_as_exact_pulses(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    # A second to answer each frame instead of 40 ms: on a CPU shared with busy processes the simulated arm
    # can be descheduled past 40 ms, and this test is about every frame being answered, not how fast.
    async with running(arm.path, ack_timeout_ms=1000) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        status = await status_when(link)
        assert list(status.pulses) == A and list(status.targets) == A
        assert link.wire_pulses == A and link.current_targets == A
        # The watchdog was configured at connect, as [link] watchdog_ms says.
        assert status.watchdog_enabled and status.watchdog_ms == 500
        assert status.version_text == "1.2.0" == link.version
        assert status.crc_errors == 0 and status.other_errors == 0
        stats = link.stats
        assert stats.acks >= 2 and stats.timeouts == 0 and stats.retries == 0
        assert stats.rtt_p50_ms is not None and stats.rtt_p95_ms >= stats.rtt_p50_ms > 0
        assert stats.bytes_out > 0 and stats.bytes_in > 0 and stats.frames_in >= stats.acks
    await trace_shows(arm, A)  # armsim's own trace agrees


async def test_a_timed_move_interpolates_on_the_board(sim_arm_factory):
    arm = sim_arm_factory()
    async with running(arm.path) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        link.send_targets(B, 600)
        await link.wait_idle()
        mid = await status_when(link, lambda s: between(A, B, s.pulses), what="a status mid-move")
        assert mid.moving and list(mid.targets) == B
        final = await status_when(link)
        assert list(final.pulses) == B


async def test_stop_preempts_a_queued_move(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    async with running(arm.path) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        link.send_targets(B, 2000)  # a slow move starts
        await link.wait_idle()
        await status_when(link, lambda s: between(A, B, s.pulses), what="the slow move under way")
        link.send_targets(A, 0)  # queued behind nothing yet ...
        link.stop()  # ... and the stop takes its place in the same instant
        assert link.current_targets is None
        await link.wait_idle()
        first = await link.request_status()
        second = await frames_pass(link, 15, since=first)  # 300 ms of the board's clock
        assert not second.moving
        assert list(second.pulses) == list(first.pulses) == list(second.targets), "the arm holds where it stopped"
        assert between(A, B, second.pulses), "stopped mid-move"
        # The queued move (A) never reached the wire, and after the stop the link believes the board's pose.
        assert link.wire_pulses == list(second.pulses)
        assert link.stats.coalesced == 0


async def test_stop_goes_before_a_setpoint_asked_after_it(sim_arm_factory):
    arm = sim_arm_factory()
    async with running(arm.path) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        link.stop()
        link.send_targets(B, 0)  # resume after the stop: must win, being newer
        await link.wait_idle()
        assert list((await status_when(link)).pulses) == B


async def test_setpoints_coalesce_latest_wins(sim_arm_factory):
    arm = sim_arm_factory(baud=9600)
    async with running(arm.path, baud=9600) as link:
        for i in range(50):  # far faster than 9600 baud can carry
            link.send_targets([1000 + 10 * i] * 6, 0)
        await link.wait_idle()
        assert link.stats.coalesced > 0
        status = await status_when(link)
        assert list(status.pulses) == [1490] * 6
        assert link.stats.frames_out < 50


async def test_a_blocked_event_loop_does_not_trip_the_watchdog(sim_arm_factory):
    """Heartbeats come from the link's own thread and ACKs are matched in the reader thread, so a loop that is
    busy for 1.5 s (a huge script line once did this) neither starves the board's 500 ms watchdog nor makes a
    live board look stalled."""
    arm = sim_arm_factory(debug=True)
    faults: list[str] = []
    async with running(arm.path, watchdog_ms=500, on_event=lambda e: e.type == "fault" and faults.append(
            e.data.get("kind"))) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        before = link.stats.frames_out
        time.sleep(1.5)  # the event loop blocked on purpose: nothing on it runs meanwhile
        written = link.stats.frames_out - before
        status = await link.request_status()
    assert written >= 10, f"only {written} heartbeats while the loop was blocked"
    assert not status.watchdog_tripped, "the firmware held the arm: no frame reached it"
    assert "watchdog" not in faults and "stall" not in faults, faults
    assert list(status.pulses) == A


async def test_watchdog_holds_the_arm_when_heartbeats_stop(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    faults: list[str] = []
    # The default 500 ms watchdog, not a shorter one: armsim descheduled on a busy machine runs the frames it
    # owes before it reads the heartbeats that arrived meanwhile, so a short watchdog trips while the host was
    # on time. For the same reason "held" is 30 frames (600 ms) without an output change, not 10.
    async with running(arm.path, watchdog_ms=500, on_event=lambda e: faults.append(e.data.get("kind"))) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        link.send_targets(B, 3000)
        await link.wait_idle()
        started = await link.request_status()
        alive = await frames_pass(link, 25, since=started)  # 500 ms: heartbeats keep the slow move going
        assert alive.moving and list(alive.targets) == B and alive.watchdog_ms == 500
        assert not alive.watchdog_tripped
        link.heartbeats_paused = True
        # > 500 ms without a frame: the firmware must hold. Watch its trace, not its STATUS (a STATUS_REQ is
        # a valid frame and feeds the watchdog again): the 3 s move changes the outputs in every 20 ms frame,
        # so thirty frames without a new line is the hold.
        trace_before = await outputs_hold(arm, frames=30)
        held = await link.request_status()
        assert held.watchdog_tripped, "STATUS latches the trip even though the request itself ended it"
        assert "watchdog" in faults, "the link reports the trip to its listener"
        assert not held.moving
        assert list(held.targets) == list(held.pulses), "tripping holds: targets := current pulses"
        assert between(A, B, held.pulses)
        assert trace_before.endswith("pulses=" + ",".join(map(str, held.pulses)))


async def test_reconnects_after_the_arm_is_killed_and_restarted(sim_arm_factory, tmp_path):
    link_path = tmp_path / "ttyARM"
    arm = sim_arm_factory(link=link_path)
    states: list[str] = []
    async with running(str(link_path), on_event=lambda e: states.append(e.data.get("state"))) as link:
        link.send_targets(A, 0)
        await link.wait_idle()
        # SIGTERM: armsim removes its symlink on the way out. (After a SIGKILL the symlink would stay and
        # point at a /dev/pts number the kernel may hand to another program's pty in the meantime.)
        arm.stop()
        await link.wait_state(LinkState.DISCONNECTED, timeout=3)
        # Nothing signals a failed reopen (the state stays DISCONNECTED): give it a few, then check that
        # nothing crashed and nothing claimed to be up. Paces the stimulus (the arm stays away a while).
        await asyncio.sleep(0.3)
        assert link.state == LinkState.DISCONNECTED
        arm = sim_arm_factory(link=link_path)
        await link.wait_state(LinkState.UP, timeout=5)
        await link.wait_idle()
        status = await status_when(link)
        assert list(status.pulses) == A, "the current targets are re-sent to the restarted board"
        assert link.stats.reconnects == 1
    assert "disconnected" in states and states.count("up") == 2


async def outputs_hold(arm, frames: int, timeout: float = 10.0) -> str:
    """armsim's last trace line once no output changed for ``frames`` frames of 20 ms."""
    seen: list[tuple[str, float]] = []

    def held() -> str | None:
        last, now = arm.debug_lines()[-1], time.monotonic()
        if not seen or seen[-1][0] != last:
            seen.append((last, now))
        return last if now - seen[-1][1] >= frames * 0.020 else None

    return await wait_until_async(held, timeout, f"armsim's outputs held still for {frames} frames")


async def test_a_missing_port_is_a_clear_error(tmp_path):
    link = ArmLink(str(tmp_path / "no-such-tty"), 115200)
    with pytest.raises(UserError) as err:
        await link.run()
    text = str(err.value)
    assert "no-such-tty" in text and "armconsole ports" in text and "--sim" in text


def _open_error_as_nobody(path: str) -> str:
    """ArmLink.run() on ``path`` as "nobody", exactly as an operator outside the dialout group: its UserError."""

    def run() -> str:
        try:
            asyncio.run(ArmLink(path, 115200).run())
        except UserError as err:
            return str(err)
        return "no error"

    return as_nobody(run)


async def test_a_port_without_permission_names_the_dialout_group():
    folder = tempfile.mkdtemp(prefix="armconsole-perm-")  # under /tmp, which "nobody" can traverse
    try:
        os.chmod(folder, 0o755)
        path = os.path.join(folder, "ttyLOCKED")
        with open(path, "w"):
            pass
        os.chmod(path, 0o600)  # like /dev/ttyUSB0: root:dialout, and the user is in neither
        if os.geteuid() == 0:
            text = _open_error_as_nobody(path)
        else:
            with pytest.raises(UserError) as err:
                await ArmLink(path, 115200).run()
            text = str(err.value)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    assert "permission denied" in text and "dialout" in text and path in text, text


async def test_a_port_another_program_holds_is_refused_as_busy(sim_arm_factory):
    import serial

    arm = sim_arm_factory()
    with serial.Serial(arm.path, 115200, exclusive=True):
        with pytest.raises(UserError) as err:
            await ArmLink(arm.path, 115200).run()
    assert "busy" in str(err.value) and arm.path in str(err.value)


@pytest.mark.parametrize(
    ("code", "words"),
    [(13, ["permission denied", "dialout", "--sim"]), (2, ["does not exist", "armconsole ports"]), (16, ["busy"])],
)
def test_open_errors_name_the_port_and_the_fix(code, words):
    # pyserial's own exception, as serial_for_url raises it (we run as root here, so EACCES cannot be
    # provoked for real; the test above does it where it can).
    import serial

    from console.link.serial_link import port_error

    exc = serial.SerialException(code, f"could not open port /dev/ttyUSB0: [Errno {code}] ...")
    text = str(port_error("/dev/ttyUSB0", exc))
    assert "/dev/ttyUSB0" in text
    for word in words:
        assert word in text


@pytest.mark.timing  # the stop must overtake ACKs that are 27 ms of wire away
async def test_stop_does_not_wait_for_a_full_window(sim_arm_factory):
    arm = sim_arm_factory(baud=9600)
    async with running(arm.path, baud=9600, window=3) as link:
        link.heartbeats_paused = True
        await link.wait_idle()
        for i in range(3):  # three setpoints in flight: the window is full for ~60 ms at 9600 baud
            link.send_targets([1000 + 100 * i] * 6, 0)
            await wait_until_async(lambda: link.in_flight == i + 1, 1, f"setpoint {i + 1} on the wire",
                                   interval=0.0005)
        assert link.in_flight == 3
        link.stop()
        for _ in range(20):  # well before the first ACK can be back (27 ms of wire at 9600 baud)
            await asyncio.sleep(0.001)
            if not link.pending:
                break
        assert link.in_flight == 4 and not link.pending, "the stop went out at once, past the window"
        await link.wait_idle()
        link.heartbeats_paused = False
        status = await link.request_status()
        # The stop flushes what is still in the OS buffer, so the arm holds at one of the three setpoints
        # (often the last); the link then believes the board, not what it last wrote.
        assert not status.moving and status.pulses[0] in (1000, 1100, 1200)
        assert list(status.pulses) == [status.pulses[0]] * 6 == link.wire_pulses


async def test_socket_urls_work_too(sim_arm_factory):
    """``socket://`` through pyserial's URL handlers: a TCP relay in front of the simulated arm's pty."""
    import os
    import socket
    import threading
    import tty

    arm = sim_arm_factory()
    fd = os.open(arm.path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def relay() -> None:
        conn, _ = server.accept()

        def pty_to_socket() -> None:
            with contextlib.suppress(OSError):
                while data := os.read(fd, 4096):
                    conn.sendall(data)

        threading.Thread(target=pty_to_socket, daemon=True).start()
        with contextlib.suppress(OSError):
            while data := conn.recv(4096):
                os.write(fd, data)
        conn.close()

    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    try:
        async with running(f"socket://127.0.0.1:{port}") as link:
            link.send_targets(A, 0)
            await link.wait_idle()
            assert list((await status_when(link)).pulses) == A
    finally:
        server.close()
        thread.join(2)
        os.close(fd)
