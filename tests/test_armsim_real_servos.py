"""armsim's options for bring-up tests: servos that need calibrating, a wire at the wrong baud rate, and a
plain SSC-32 (firmware/README.md, "The simulated arm").

- ``--miscalibrate SEED`` / ``--servos FILE`` give each servo its own centre, gain and direction, and
  ``--angles PATH`` says where each horn physically is: what a person would see on a real arm.
- ``--baud 9600`` refuses a client whose pty speed is another rate (pyserial always sets one), as a UART at the
  wrong rate would: a console at 115200 cannot talk to it.
- ``--ssc32-only`` answers like a stock SSC-32: the SSC-32 subset, an SSC-32 VER line, no binary frames.
"""

from __future__ import annotations

import asyncio
import re

import pytest
import serial

from console.link import protocol as p
from console.link.serial_link import ArmLink, LinkState
from tests.helpers import wait_until
from tests.link_helpers import running_link, status_when

pytestmark = pytest.mark.timeout(60)


def commanded(arm, pulses: list[int]):
    """armsim's report once the outputs are ``pulses``: (frame, pulses, degrees)."""
    wait_until(lambda: (arm.physical() or (0, None, None))[1] == pulses, 10, f"armsim reports {pulses}")
    return arm.physical()


def test_default_servos_are_calibrated_by_construction(sim_arm_factory, tmp_path):
    arm = sim_arm_factory(angles=tmp_path / "angles")
    wait_until(lambda: arm.physical() is not None, 5, "the first report")
    assert arm.physical()[1:] == ([0] * 6, [0.0] * 6)  # before any pulse: off, at centre
    with serial.Serial(arm.path, 115200, timeout=2) as port:
        port.write(b"#0P1600 #1P1400 #2P2400 #3P600 #4P1500 #5P1750\r")
        _, _, degrees = commanded(arm, [1600, 1400, 2400, 600, 1500, 1750])
    assert degrees == [10.0, -10.0, 90.0, -90.0, 0.0, 25.0]  # 1500 us centre, 10 us/deg, +1


def test_servos_from_a_file_take_their_own_angle(sim_arm_factory, tmp_path):
    servos = tmp_path / "servos.txt"
    servos.write_text("# ch offset_us us_per_deg direction\n0 20 8 -1\n3 -40 11 1  # the wrist\n")
    arm = sim_arm_factory(angles=tmp_path / "angles", args=("--servos", str(servos)))
    with serial.Serial(arm.path, 115200, timeout=2) as port:
        port.write(b"#0P1600 #3P1570 #1P1600\r")
        _, _, degrees = commanded(arm, [1600, 1600, 0, 1570, 0, 0])
    assert degrees[0] == -10.0  # -(1600 - 1520) / 8
    assert degrees[3] == 10.0  # (1570 - 1460) / 11
    assert degrees[1] == 10.0  # channels the file does not name keep the defaults


def test_miscalibrated_servos_are_seeded_and_differ_from_the_defaults(sim_arm_factory, tmp_path):
    reports = []
    for run, seed in enumerate((7, 7, 8)):
        arm = sim_arm_factory(angles=tmp_path / f"angles{run}", args=("--miscalibrate", str(seed)))
        with serial.Serial(arm.path, 115200, timeout=2) as port:
            port.write(b"#0P1500 #1P1500 #2P1500 #3P1500 #4P1500 #5P1500\r")
            centre = commanded(arm, [1500] * 6)[2]
            port.write(b"#0P1800 #1P1800 #2P1800 #3P1800 #4P1800 #5P1800\r")
            turned = commanded(arm, [1800] * 6)[2]
        arm.stop()
        reports.append((centre, turned))
    assert reports[0] == reports[1] and reports[0] != reports[2]  # one seed, one arm, on every machine
    centre, turned = reports[0]
    assert all(20.0 / 11 - 1e-9 <= abs(c) <= 80.0 / 8 + 1e-9 for c in centre)  # 20..80 us off centre at 8..11 us/deg
    gains = [300.0 / abs(t - c) for c, t in zip(centre, turned)]
    assert all(7.99 <= g <= 11.01 for g in gains) and any(abs(g - 10.0) > 0.2 for g in gains)
    assert turned[1] < centre[1] and turned[4] < centre[4]  # at least these two are mounted the other way


def test_a_console_at_the_wrong_baud_gets_no_answer(sim_arm_factory):
    arm = sim_arm_factory(baud=9600, debug=True)
    with serial.Serial(arm.path, 115200, timeout=0.5) as port:
        port.write(b"VER\r")
        assert port.read(64) == b""  # framing errors at the board: nothing parsed, nothing answered
    with serial.Serial(arm.path, 9600, timeout=2) as port:
        port.write(b"VER\r")
        assert re.fullmatch(rb"ARMFW 1\.2\.0\+\S+\r", port.read_until(b"\r"))


async def test_a_link_at_115200_never_comes_up_against_a_board_at_9600(sim_arm_factory):
    arm = sim_arm_factory(baud=9600)
    link = ArmLink(arm.path, 115200)
    task = asyncio.create_task(link.run())
    try:
        with pytest.raises(TimeoutError):
            await link.wait_state(LinkState.UP, timeout=2.0)
    finally:
        await link.close()
        await task
    async with running_link(arm.path, baud=9600) as link:  # the same board at its own rate
        assert (await link.request_status()).version_text == "1.2.0"


def test_ssc32_only_speaks_no_binary_and_says_ssc32(sim_arm_factory):
    arm = sim_arm_factory(args=("--ssc32-only",))
    with serial.Serial(arm.path, 115200, timeout=0.5) as port:
        port.write(b"VER\r")
        assert port.read_until(b"\r") == b"SSC32-V2.50USB\r"
        port.write(p.encode(p.StatusRequest(), seq=1))
        assert port.read(64) == b""  # no STATUS, no NAK: a stock board ignores the frame
        # what is left of the frame (its printable CRC bytes) starts a garbage line, as on a stock board:
        # ESC throws it away before the next command
        port.write(b"\x1b#2P1200\rQP2\r")
        assert port.read(1) == bytes([120])


async def test_the_console_drives_an_ssc32_only_board(sim_arm_factory):
    arm = sim_arm_factory(args=("--ssc32-only",))
    async with running_link(arm.path, board="ssc32") as link:
        assert link.version == "SSC32-V2.50USB"
        link.send_targets([1000, 1100, 1200, 1300, 1400, 1500], 0)
        status = await status_when(link, lambda s: list(s.pulses) == [1000, 1100, 1200, 1300, 1400, 1500])
        assert not status.moving


def test_the_console_starts_armsim_with_these_options(armsim_binary, tmp_path, monkeypatch):
    from console.link.virtual import ENV_VAR, start_sim

    monkeypatch.setenv(ENV_VAR, str(armsim_binary))
    sim = start_sim(extra_args=("--miscalibrate", "3", "--eeprom", str(tmp_path / "ee.bin")))
    try:
        with serial.Serial(sim.path, 115200, timeout=2) as port:
            port.write(p.encode(p.LimitsRequest(), seq=1))
            head = port.read(4)
            assert head[:4] == bytes([0xA5, 26, 1, 0x83])  # a LIMITS reply: the EEPROM option is in use
    finally:
        sim.stop()
    assert (tmp_path / "ee.bin").stat().st_size == 256
