"""The pulse limits messages of firmware/PROTOCOL.md ("Pulse limits in EEPROM"): byte layouts and round trips.

The same bytes are checked against the firmware itself in firmware/host/test_limits.c and, over the pty, in
tests/test_link_limits.py.
"""

from __future__ import annotations

import struct

import pytest

from console.link import protocol as p

NARROW = ((900, 2100), (800, 2200), (700, 2300), (1000, 2000), (600, 2400), (1100, 1900))


def test_limits_request_layout():
    wire = p.encode(p.LimitsRequest(), seq=5)
    assert wire[:5] == bytes([0xA5, 1, 5, 0x08, 0])
    assert p.FrameDecoder().feed(p.encode(p.LimitsRequest(p.LimitsTable.COMPILED), seq=6)) == [
        p.Frame(6, p.LimitsRequest(1))]
    with pytest.raises(ValueError):
        p.LimitsRequest(2)


def test_limits_set_layout_is_min_max_pairs():
    message = p.LimitsSet(NARROW)
    wire = p.encode(message, seq=7)
    assert wire[:4] == bytes([0xA5, 24, 7, 0x09])
    assert wire[4:28] == struct.pack("<12H", *(v for pair in NARROW for v in pair))
    assert p.FrameDecoder().feed(wire) == [p.Frame(7, message)]
    assert p.MsgType.LIMITS_SET not in p.MOTION_TYPES  # it moves nothing
    for bad in (NARROW[:5], ((900, 2100, 3),) + NARROW[1:], ((-1, 2100),) + NARROW[1:], ((0, 65536),) + NARROW[1:]):
        with pytest.raises(ValueError):
            p.LimitsSet(bad)


def test_limits_reply_round_trip_and_json():
    reply = p.Limits(p.LimitsTable.IN_FORCE, p.LimitsOrigin.EEPROM, NARROW)
    payload = reply.payload()
    assert len(payload) == 26 and payload[:2] == b"\x00\x01"
    assert p.FrameDecoder().feed(p.encode(reply, seq=9)) == [p.Frame(9, reply)]
    assert reply.from_eeprom and not p.Limits(1, 0, NARROW).from_eeprom
    assert reply.to_json() == {"table": "in_force", "origin": "eeprom", "windows": [list(w) for w in NARROW]}
    decoder = p.FrameDecoder()
    raw = bytes([25, 3, 0x83]) + payload[:25]
    crc = p.crc16_ccitt(raw)
    assert decoder.feed(b"\xa5" + raw + bytes([crc & 0xFF, crc >> 8])) == []
    assert decoder.stats.payload_errors == 1  # a LIMITS of the wrong size is a payload error


def test_limit_refusals_are_nak_reasons():
    assert (p.NakReason.LIMITS, p.NakReason.POSITION, p.NakReason.EEPROM) == (7, 8, 9)
    assert p.Nak(7).reason_name == "limits" and p.Nak(9).reason_name == "eeprom"
    assert p.REFUSAL_REASONS == {7, 8, 9}
