"""The board's pulse limits over the real link: ``ArmLink.read_limits`` / ``write_limits`` (BinarySession)
against the simulated arm, whose data EEPROM is a file (``armsim --eeprom``), so a power cycle is a restart.

What the console reports is what the board answered: write_limits returns the table the board read back after
its ACK, and a refusal (NAK) raises ``LimitsRefused`` with the board unchanged and the link still UP.
"""

from __future__ import annotations

import pytest

from console.link import protocol as p
from console.link.board_limits import LimitsRefused, NoBoardLimits
from console.link.serial_link import LinkState
from tests.link_helpers import running_link, status_when

pytestmark = pytest.mark.timeout(60)

COMPILED = ((500, 2500),) * 6
NARROW = ((900, 2100), (800, 2200), (700, 2300), (1000, 2000), (600, 2400), (1100, 1900))


async def test_a_blank_eeprom_gives_the_compiled_table(sim_arm_factory, tmp_path):
    arm = sim_arm_factory(eeprom=tmp_path / "eeprom.bin")
    async with running_link(arm.path) as link:
        in_force = await link.read_limits()
        assert (in_force.table, in_force.origin, in_force.windows) == (0, p.LimitsOrigin.COMPILED, COMPILED)
        bounds = await link.read_limits(p.LimitsTable.COMPILED)
        assert bounds.table == p.LimitsTable.COMPILED and bounds.windows == COMPILED
    assert (tmp_path / "eeprom.bin").read_bytes() == b"\xff" * 256  # created blank, as a new PIC's EEPROM


async def test_written_limits_survive_a_power_cycle_and_clamp_setpoints(sim_arm_factory, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    arm = sim_arm_factory(eeprom=eeprom)
    async with running_link(arm.path) as link:
        stored = await link.write_limits(NARROW)
        assert stored.windows == NARROW and stored.from_eeprom
    arm.stop()
    image = eeprom.read_bytes()
    assert image[:2] == b"\x01\x06" and int.from_bytes(image[26:28], "little") == p.crc16_ccitt(image[:26])

    arm = sim_arm_factory(eeprom=eeprom)  # the same EEPROM after a power cycle
    async with running_link(arm.path) as link:
        back = await link.read_limits()
        assert back.windows == NARROW and back.from_eeprom
        link.send_targets([500] * 6, 0)
        low = await status_when(link, lambda s: s.pulses[0] != 0 and not s.moving)
        assert list(low.pulses) == [lo for lo, _ in NARROW]
        link.send_targets([2500] * 6, 0)
        high = await status_when(link, lambda s: s.pulses[0] == NARROW[0][1] and not s.moving)
        assert list(high.pulses) == [hi for _, hi in NARROW]


async def test_widening_is_refused_and_changes_nothing(sim_arm_factory, tmp_path):
    arm = sim_arm_factory(eeprom=tmp_path / "eeprom.bin")
    async with running_link(arm.path) as link:
        await link.write_limits(NARROW)
        wider = list(NARROW)
        wider[4] = (600, 2501)
        with pytest.raises(LimitsRefused) as refused:
            await link.write_limits(wider)
        assert refused.value.reason == p.NakReason.LIMITS and refused.value.reason_name == "limits"
        with pytest.raises(LimitsRefused):
            await link.write_limits([(1500, 1500)] + list(NARROW[1:]))  # an empty window
        assert (await link.read_limits()).windows == NARROW
        assert link.state == LinkState.UP  # a refusal is an answer, not a link fault
        # narrowing again, and back to the compiled bounds, are both allowed
        assert (await link.write_limits(COMPILED)).windows == COMPILED


async def test_limits_that_would_jump_a_servo_are_refused(sim_arm_factory, tmp_path):
    arm = sim_arm_factory(eeprom=tmp_path / "eeprom.bin")
    async with running_link(arm.path) as link:
        link.send_targets([2400] * 6, 0)
        await status_when(link, lambda s: list(s.pulses) == [2400] * 6)
        with pytest.raises(LimitsRefused) as refused:
            await link.write_limits(NARROW)  # channel 0 would have to jump from 2400 to 2100
        assert refused.value.reason == p.NakReason.POSITION
        link.send_targets([1500] * 6, 0)
        await status_when(link, lambda s: list(s.pulses) == [1500] * 6)
        assert (await link.write_limits(NARROW)).windows == NARROW


async def test_a_corrupt_eeprom_falls_back_to_the_compiled_table(sim_arm_factory, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    arm = sim_arm_factory(eeprom=eeprom)
    async with running_link(arm.path) as link:
        await link.write_limits(NARROW)
    arm.stop()
    image = bytearray(eeprom.read_bytes())
    image[7] ^= 0x10
    eeprom.write_bytes(bytes(image))
    arm = sim_arm_factory(eeprom=eeprom)
    async with running_link(arm.path) as link:
        back = await link.read_limits()
        assert back.windows == COMPILED and back.origin == p.LimitsOrigin.COMPILED


async def test_an_ssc32_board_has_no_stored_limits(sim_arm):
    async with running_link(sim_arm, board="ssc32") as link:
        with pytest.raises(NoBoardLimits):
            await link.read_limits()
