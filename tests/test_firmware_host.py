"""The simulated arm (firmware/build/armsim) over its pty, through pyserial.

armsim is the real firmware core compiled for the host, so these tests check
the firmware's behaviour end to end on a real pseudo-terminal: framing, both
protocols, interpolation timing on the host clock, wire pacing, reconnects.
The frame encoder below is deliberately tiny and independent of
console/link/protocol.py, so the two implementations check each other.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import struct
import subprocess
import time

import pytest
import serial

from tests.helpers import wait_until
from tests.reference_crc import crc16

SYNC = 0xA5
SET_TARGETS, STOP, LIMP, STATUS_REQ, HEARTBEAT, WATCHDOG_CFG, SLEW_CFG = 1, 2, 3, 4, 5, 6, 7
ACK, NAK, STATUS = 0x80, 0x81, 0x82
NAK_STALE = 6
STATUS_FORMAT = "<6H6HBHHHHHHBBBHI"  # 46 bytes (firmware 1.2), see firmware/PROTOCOL.md
# VER: the version and the git revision armsim was built from (8 hex digits; "unknown" outside git)
VER_LINE = rb"ARMFW 1\.2\.0\+([0-9a-f]{8}|unknown)\r"


def frame(seq: int, kind: int, payload: bytes = b"") -> bytes:
    body = bytes([len(payload), seq, kind]) + payload
    return bytes([SYNC]) + body + struct.pack("<H", crc16(body))


def read_frame(port) -> tuple[int, int, bytes]:
    """Read one board->host frame and check its CRC; returns (seq, type, payload)."""
    head = port.read(4)
    assert len(head) == 4 and head[0] == SYNC, f"no frame header, got {head!r}"
    length = head[1]
    rest = port.read(length + 2)
    assert len(rest) == length + 2, "truncated frame"
    body = head[1:] + rest[:length]
    assert struct.unpack("<H", rest[length:])[0] == crc16(body), "bad CRC from the board"
    return head[2], head[3], rest[:length]


def status(port, seq: int = 200) -> dict:
    port.write(frame(seq, STATUS_REQ))
    rseq, kind, payload = read_frame(port)
    assert (rseq, kind, len(payload)) == (seq, STATUS, 46)
    v = struct.unpack(STATUS_FORMAT, payload)
    return {
        "pulses": list(v[0:6]),
        "targets": list(v[6:12]),
        "flags": v[12],
        "watchdog_ms": v[13],
        "frames_ok": v[14],
        "crc_errors": v[15],
        "other_errors": v[16],
        "ascii_errors": v[17],
        "frame_count": v[18],
        "version": v[19:22],
        "seq_ref": None if v[22] == 0xFFFF else v[22],
        "revision": v[23],
    }


def status_when(port, condition, seq: int = 210, timeout: float = 10.0) -> dict:
    """The first status that satisfies ``condition``, polled (seq, seq+1, ...); fails after ``timeout``."""
    seqs = iter(range(seq, seq + 10_000))
    last: list[dict] = []

    def poll() -> dict | None:
        last[:] = [status(port, next(seqs) % 256)]
        return last[0] if condition(last[0]) else None

    return wait_until(poll, timeout, lambda: f"the board's status met the condition; last {last}")


def frames_later(port, frames: int, since: dict, seq: int = 220) -> dict:
    """The first status at least ``frames`` of the board's 20 ms frames after ``since``."""
    return status_when(port, lambda s: (s["frame_count"] - since["frame_count"]) & 0xFFFF >= frames, seq)


def set_targets(port, seq: int, pulses: list[int], move_ms: int) -> None:
    port.write(frame(seq, SET_TARGETS, struct.pack("<7H", *pulses, move_ms)))
    assert read_frame(port)[:2] == (seq, ACK)


@pytest.fixture
def port(sim_arm):
    with serial.Serial(sim_arm, 115200, timeout=2) as p:
        yield p


def test_boot_state_is_park_with_outputs_off(port):
    s = status(port)
    assert s["pulses"] == [0] * 6 and s["targets"] == [0] * 6
    assert s["flags"] == 0x10  # limp only: not started, no watchdog
    assert s["version"] == (1, 2, 0)
    port.write(b"#0P1500\r")  # no T: jumps, starting from park
    assert status(port, 201)["pulses"] == [1500, 0, 0, 0, 0, 0]


def test_binary_set_targets_shows_exact_clamped_pulses(port):
    set_targets(port, 1, [1234, 2500, 501, 3000, 100, 0], 0)
    s = status(port)
    assert s["pulses"] == [1234, 2500, 501, 2500, 500, 0]
    assert s["targets"] == s["pulses"]
    assert s["flags"] & 0x02 and not s["flags"] & 0x01


def test_duplicate_is_acked_but_not_applied_again(port):
    set_targets(port, 7, [1000] * 6, 0)
    port.write(b"#0P2000\r")
    set_targets(port, 7, [1000] * 6, 0)  # a retry of seq 7: ACKed, ignored
    assert status(port)["pulses"][0] == 2000
    set_targets(port, 8, [1000] * 6, 0)  # a new seq is applied
    assert status(port, 9)["pulses"][0] == 1000


def test_an_older_set_targets_after_a_newer_one_is_refused_as_stale(port):
    set_targets(port, 20, [1000] * 6, 0)
    set_targets(port, 22, [1200] * 6, 0)
    port.write(frame(21, SET_TARGETS, struct.pack("<7H", *[1800] * 6, 0)))  # a retry that lost the race
    assert read_frame(port) == (21, NAK, bytes([NAK_STALE]))
    s = status(port, 23)
    assert s["pulses"] == [1200] * 6 and s["seq_ref"] == 22
    port.write(frame(24, WATCHDOG_CFG, struct.pack("<H", 0)))  # a new session: the reference is forgotten
    assert read_frame(port)[:2] == (24, ACK)
    set_targets(port, 1, [1300] * 6, 0)
    assert status(port, 2)["pulses"] == [1300] * 6


def test_slew_cfg_turns_a_jump_into_a_ramp_at_the_limit(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    with serial.Serial(arm.path, 115200, timeout=2) as port:
        set_targets(port, 1, [1000] * 6, 0)
        port.write(frame(2, SLEW_CFG, struct.pack("<6H", 20, 20, 20, 20, 20, 20)))
        assert read_frame(port)[:2] == (2, ACK)
        set_targets(port, 3, [1500] * 6, 0)  # asks for a jump of 500 us
        wait_until(lambda: status(port)["pulses"][0] == 1500, 5, "the ramp to arrive", interval=0.05)
    ch0 = [int(line.split("pulses=")[1].split(",")[0]) for line in arm.debug_lines()]
    ramp = [1000] + [v for v in ch0 if v > 1000]  # the frame at 1000 may pass before the jump arrives
    steps = [b - a for a, b in zip(ramp, ramp[1:])]
    assert steps == [20] * 25, steps  # one line per frame: 25 frames of exactly 20 us


def test_corrupted_frame_gets_nak_and_the_next_frame_still_counts(port):
    bad = bytearray(frame(3, SET_TARGETS, struct.pack("<7H", *[2000] * 6, 0)))
    bad[6] ^= 0x40
    good = frame(4, SET_TARGETS, struct.pack("<7H", *[1100] * 6, 0))
    port.write(bytes(bad) + good)
    assert read_frame(port) == (3, NAK, bytes([1]))
    assert read_frame(port)[:2] == (4, ACK)
    s = status(port)
    assert s["pulses"] == [1100] * 6 and s["crc_errors"] == 1


@pytest.mark.timing  # the move's duration, in wall-clock time
def test_ssc32_group_with_t_ramps_and_arrives_together(sim_arm_factory):
    arm = sim_arm_factory(debug=True)
    with serial.Serial(arm.path, 115200, timeout=2) as port:
        port.write(b"#0P1500 #1P1500\rQP0 QP1\r")
        assert list(port.read(2)) == [150, 150]  # applied (no T: at once) before the timed move starts
        t0 = time.monotonic()
        port.write(b"#0P1000 #1P2300 T500\rQ\r")
        assert port.read(1) == b"+"
        while True:
            port.write(b"Q\r")
            if port.read(1) == b".":
                break
            assert time.monotonic() - t0 < 2.0, "the move never finished"
        elapsed = time.monotonic() - t0
        port.write(b"QP0 QP1\r")
        assert list(port.read(2)) == [100, 230]
    assert 0.45 <= elapsed <= 1.5, elapsed  # the exact timing is checked per frame below
    ramp = [line for line in arm.debug_lines() if ",0,0,0,0" in line]
    pulses = [tuple(int(p) for p in line.split("pulses=")[1].split(",")[:2]) for line in ramp]
    moving = [p for p in pulses if p != (1500, 1500)]
    assert len(moving) == 25  # 500 ms = 25 frames, one step per frame
    assert moving[-1] == (1000, 2300)
    steps0 = {a[0] - b[0] for a, b in zip(moving, moving[1:])}
    steps1 = {b[1] - a[1] for a, b in zip(moving, moving[1:])}
    assert steps0 == {20} and steps1 <= {32, 33}  # linear: 500/25 and 800/25


def test_speed_limit_makes_the_group_slower(port):
    port.write(b"#2P1500\r")
    port.write(b"#2P2500S1000 #3P1600 T100\r")  # 1000 us at 1000 us/s: 1 s wins over T100
    s = status_when(port, lambda s: s["pulses"][2] >= 1800)  # 0.3 s in: had T100 won, the group would be done
    assert s["flags"] & 0x01
    assert 1300 < s["pulses"][2] < 2300 and s["pulses"][3] < 1600 and s["pulses"][3] > 1500


def test_q_qp_ver_and_invalid_lines(port):
    port.write(b"ver\r")
    assert re.fullmatch(VER_LINE, port.read_until(b"\r"))
    port.write(b"#0p1230\r qp0\r")
    assert list(port.read(1)) == [123]
    port.write(b"#0P2000 #9P1000\r#0P900#1P\x1b#0P800 QP0\r")  # bad line, ESC-cancelled line
    assert list(port.read(1)) == [80]
    s = status(port)
    assert s["ascii_errors"] == 1 and s["pulses"][0] == 800


def test_limp_and_stop(port):
    set_targets(port, 1, [1500] * 6, 0)
    port.write(b"#5P0\r")
    assert status(port)["pulses"] == [1500] * 5 + [0]
    set_targets(port, 2, [2500] * 6, 2000)
    status_when(port, lambda s: s["pulses"][0] > 1500)  # under way
    port.write(frame(3, STOP))
    assert read_frame(port)[:2] == (3, ACK)
    stopped = status(port)
    held = stopped["pulses"]
    later = frames_later(port, 5, since=stopped)
    assert later["pulses"] == held and later["targets"] == held and not later["flags"] & 1
    assert 1500 < held[0] < 2500
    port.write(frame(5, LIMP))
    assert read_frame(port)[:2] == (5, ACK)
    assert status(port, 6)["pulses"] == [0] * 6


@pytest.mark.timing  # the silences are the stimulus: any frame, a status request too, feeds the watchdog
def test_watchdog_holds_and_reports_trip(port):
    port.write(frame(1, WATCHDOG_CFG, struct.pack("<H", 300)))
    assert read_frame(port)[:2] == (1, ACK)
    set_targets(port, 2, [2500] * 6, 0)
    set_targets(port, 3, [500] * 6, 3000)  # -13.33 us per frame for 150 frames
    time.sleep(0.8)  # no frames: trips at the 16th frame tick (300-320 ms)
    s = status(port, 4)  # this valid frame clears the trip, and reports it
    assert s["watchdog_ms"] == 300 and s["flags"] & 0x0C == 0x0C
    # the trip holds before the 16th step: exactly 15 steps were taken
    assert s["pulses"] == [2300] * 6 and s["targets"] == [2300] * 6
    time.sleep(0.1)  # well inside the timeout
    s = status(port, 5)
    assert s["pulses"] == [2300] * 6 and not s["flags"] & 0x08  # the old move did not resume
    time.sleep(0.6)  # silent again, past the timeout
    assert status(port, 6)["flags"] & 0x08  # tripped again with no traffic


@pytest.mark.timing  # bytes per second on the wire, in wall-clock time
def test_pacing_at_9600_baud(sim_arm_factory):
    arm = sim_arm_factory(baud=9600)
    with serial.Serial(arm.path, 9600, timeout=3) as port:
        requests = b"".join(frame(i, STATUS_REQ) for i in range(5))  # 5 x 6 bytes out
        t0 = time.monotonic()
        port.write(requests)
        reply = port.read(5 * 46)  # 230 bytes back
        elapsed = time.monotonic() - t0
    assert len(reply) == 230
    # the first reply starts after one 6-byte request; then 230 bytes at 960 B/s
    expected = (6 + 230) / 960
    assert expected * 0.95 <= elapsed <= expected + 0.5, (elapsed, expected)


def test_a_reply_reaches_the_client_in_one_piece(sim_arm_factory):
    """A status reply (52 bytes, 54 ms on a 9600 baud wire) is in the client's input all at once, at the
    time its last byte crossed the wire: a UART sends a frame's bytes back to back. armsim once wrote each
    byte at its own wire time, and when a loaded machine descheduled it between two of them, the console
    saw a frame with a hole in it and gave it up as malformed: a fault no real board makes."""
    arm = sim_arm_factory(baud=9600)
    size = 4 + struct.calcsize(STATUS_FORMAT) + 2  # SYNC, LEN, SEQ, TYPE, payload, CRC
    with serial.Serial(arm.path, 9600, timeout=3) as port:
        for seq in range(3):
            port.write(frame(seq, STATUS_REQ))
            assert port.read(1) == bytes([SYNC])
            waiting = port.in_waiting  # the rest of the frame came with its first byte
            rest = port.read(size - 1)
            assert waiting == size - 1, f"{waiting} of {size - 1} bytes behind the first"
            assert rest[2] == STATUS and len(rest) == size - 1


def test_port_survives_close_and_reopen_and_link_follows(sim_arm_factory, tmp_path):
    link = tmp_path / "ttyARM"
    arm = sim_arm_factory(link=link)
    assert os.readlink(link) == arm.path
    for i in range(3):
        with serial.Serial(str(link), 115200, timeout=2) as port:
            port.write(b"#1P1%d00\rQP1\r" % (i + 1))
            assert list(port.read(1)) == [110 + 10 * i]
        time.sleep(0.05)  # paces the stimulus: the port stays closed a moment, as between two programs
    assert arm.stop() == 0
    assert not os.path.lexists(link)
    second = sim_arm_factory(link=link)  # the port comes back under the same name
    with serial.Serial(str(link), 115200, timeout=2) as port:
        port.write(b"VER\r")
        assert port.read_until(b"\r").startswith(b"ARMFW")
    assert second.stop() == 0


def test_burst_at_full_line_rate_loses_nothing(port):
    # 100 SET_TARGETS back to back (2000 bytes, about 174 ms at 115200), then a burst of ASCII lines
    frames = b"".join(
        frame(i, SET_TARGETS, struct.pack("<7H", *[1000 + 10 * i] * 6, 0)) for i in range(100)
    )
    port.write(frames)
    replies = [read_frame(port)[:2] for _ in range(100)]
    assert replies == [(i, ACK) for i in range(100)]
    assert status(port)["pulses"] == [1990] * 6
    port.write(b"".join(b"#%dP%d\r" % (i % 6, 600 + i) for i in range(300)) + b"QP0 QP5\r")
    assert list(port.read(2)) == [(600 + 294) // 10, (600 + 299) // 10]
    s = status(port, 201)
    assert s["frames_ok"] == 102 and s["ascii_errors"] == 0 and s["crc_errors"] == 0


def test_fd_mode_on_a_socketpair_and_sigint(armsim_binary):
    ours, theirs = socket.socketpair()
    with ours:
        proc = subprocess.Popen(
            [str(armsim_binary), "--fd", str(theirs.fileno()), "--baud", "0"],
            pass_fds=[theirs.fileno()],
            stdout=subprocess.PIPE,
        )
        theirs.close()
        try:
            assert proc.stdout.readline().decode().strip() == f"fd:{proc.args[2]}"
            ours.settimeout(2)
            ours.sendall(b"#4P1700\rVER\rQP4\r")
            got = b""
            while not (b"\r" in got and len(got) > got.index(b"\r") + 1):
                got += ours.recv(64)
            assert re.fullmatch(VER_LINE + bytes([170]), got)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(5) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            proc.stdout.close()


def test_fd_mode_ends_on_eof(armsim_binary):
    ours, theirs = socket.socketpair()
    proc = subprocess.Popen(
        [str(armsim_binary), "--fd", str(theirs.fileno())], pass_fds=[theirs.fileno()], stdout=subprocess.PIPE
    )
    theirs.close()
    try:
        proc.stdout.readline()
        ours.close()  # nobody will ever talk to it again
        assert proc.wait(5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def test_bad_arguments_are_refused(armsim_binary):
    result = subprocess.run([str(armsim_binary), "--baud", "fast"], capture_output=True, text=True, timeout=5)
    assert result.returncode == 2 and "bad argument" in result.stderr and "usage" in result.stderr
