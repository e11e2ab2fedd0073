"""The binary frame codec: round trips, arbitrary chunking, and corruption counted and dropped, never delivered."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.link import protocol as p
from tests.reference_crc import crc16

u16 = st.integers(0, 0xFFFF)
byte = st.integers(0, 0xFF)
six = st.lists(u16, min_size=6, max_size=6).map(tuple)

messages = st.one_of(
    st.builds(p.SetTargets, six, u16),
    st.just(p.Stop()),
    st.just(p.Limp()),
    st.just(p.StatusRequest()),
    st.just(p.Heartbeat()),
    st.builds(p.WatchdogConfig, u16),
    st.builds(p.SlewConfig, six),
    st.just(p.Ack()),
    st.builds(p.Nak, byte),
    st.builds(
        p.Status,
        pulses=six,
        targets=six,
        flags=byte,
        watchdog_ms=u16,
        frames_ok=u16,
        crc_errors=u16,
        other_errors=u16,
        ascii_errors=u16,
        frame_count=u16,
        version=st.tuples(byte, byte, byte),
        seq_ref=st.one_of(st.none(), byte),
    ),
)
frames = st.builds(p.Frame, st.integers(0, 255), messages)


def encode_all(items: list[p.Frame]) -> bytes:
    return b"".join(p.encode(f.message, f.seq) for f in items)


def feed_in_chunks(decoder: p.FrameDecoder, data: bytes, cuts: list[int]) -> list[p.Frame]:
    out: list[p.Frame] = []
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    for a, b in zip(points, points[1:]):
        out.extend(decoder.feed(data[a:b]))
    return out


def test_crc_matches_the_ccitt_false_check_value():
    # The standard check value of CRC-16/CCITT-FALSE for the ASCII string "123456789".
    assert p.crc16_ccitt(b"123456789") == 0x29B1 == crc16(b"123456789")


@given(st.binary(max_size=4 * (p.MAX_PAYLOAD + p.OVERHEAD)))
def test_crc_agrees_with_the_bitwise_reference_on_random_data(body):
    assert p.crc16_ccitt(body) == crc16(body)


def test_frame_layout_is_sync_len_seq_type_payload_crc_little_endian():
    wire = p.encode(p.WatchdogConfig(500), seq=7)
    assert wire[:4] == bytes([0xA5, 2, 7, 0x06])
    assert wire[4:6] == (500).to_bytes(2, "little")
    crc = p.crc16_ccitt(wire[1:6])
    assert wire[6:] == bytes([crc & 0xFF, crc >> 8])
    assert p.frame_size(p.WatchdogConfig(500)) == len(wire)


def test_status_payload_fits_the_length_limit():
    status = p.Status((1500,) * 6, (1500,) * 6, 0x1F, 500, 1, 2, 3, 4, 5, (1, 2, 3))
    assert len(status.payload()) <= p.MAX_PAYLOAD
    assert status.moving and status.started and status.watchdog_enabled and status.watchdog_tripped
    assert status.limp and status.version_text == "1.2.3"


def test_slew_config_layout_and_round_trip():
    message = p.SlewConfig((20, 0, 30, 65535, 1, 2))
    wire = p.encode(message, seq=9)
    assert wire[:4] == bytes([0xA5, 12, 9, 0x07])
    assert wire[4:16] == b"".join(v.to_bytes(2, "little") for v in (20, 0, 30, 65535, 1, 2))
    assert p.FrameDecoder().feed(wire) == [p.Frame(9, message)]
    assert p.MsgType.SLEW_CFG not in p.MOTION_TYPES  # a setting: it moves nothing by itself


def test_status_carries_the_sequence_reference_and_reads_firmware_1_0():
    status = p.Status((1500,) * 6, (1500,) * 6, 0x02, 500, 1, 2, 3, 4, 5, (1, 1, 0), seq_ref=200)
    payload = status.payload()
    assert len(payload) == p.STATUS_PAYLOAD_SIZE == 46  # firmware 1.2: 42 bytes of 1.1, then the revision
    assert payload[40:42] == (200).to_bytes(2, "little")
    assert p.Status.from_payload(payload) == status and status.to_json()["seq_ref"] == 200
    none = p.Status.from_payload(payload[:40] + p.NO_SEQ_REF.to_bytes(2, "little") + payload[42:])
    assert none.seq_ref is None and none.payload() == payload[:40] + b"\xff\xff" + payload[42:]
    # firmware 1.1.0 sent 42 bytes (no revision), 1.0.0 40 bytes: same fields, no reference
    assert p.Status.from_payload(payload[:42]) == status
    assert p.Status.from_payload(payload[:40]).seq_ref is None


def test_status_carries_the_git_revision():
    status = p.Status((1500,) * 6, (0,) * 6, 0, 0, 0, 0, 0, 0, 7, (1, 2, 0), seq_ref=None, revision="1a2b3c4d")
    payload = status.payload()
    assert payload[42:] == bytes.fromhex("4d3c2b1a")  # u32 little-endian: the firmware sends two u16, low first
    back = p.Status.from_payload(payload)
    assert back.revision == "1a2b3c4d" and back.firmware_text == "1.2.0+1a2b3c4d"
    assert back.to_json()["revision"] == "1a2b3c4d"
    unknown = p.Status.from_payload(payload[:42] + bytes(4))
    assert unknown.revision is None and unknown.firmware_text == "1.2.0+unknown"
    assert p.Status.from_payload(payload + b"\x01\x02").revision == "1a2b3c4d"  # a later firmware's extra bytes
    assert p.Status.from_payload(payload[:42]).firmware_text == "1.2.0+unknown"
    with pytest.raises(ValueError):
        p.Status((1500,) * 6, (0,) * 6, 0, 0, 0, 0, 0, 0, 7, (1, 2, 0), revision="XYZ")


def test_stale_is_a_nak_reason():
    assert p.Nak(6).reason_name == "stale" and p.NakReason.STALE == 6


def test_slew_us_per_frame_from_calibration_and_speed_limits():
    # 10 us/deg at 120 deg/s is 24 us per 20 ms frame; 25 % margin: 30 (not 31 from float rounding)
    assert p.slew_us_per_frame([10.0] * 6, [120.0] * 6) == (30,) * 6
    got = p.slew_us_per_frame([10, -10, 8.3, 10, 10, 10], [120, 120, 90, None, float("inf"), 0.01])
    assert got == (30, 30, 19, 0, 0, 1)  # direction does not matter; no limit is 0; never below 1 us
    assert p.slew_us_per_frame([10] * 6, [120] * 6, margin=1.0) == (24,) * 6
    assert p.slew_us_per_frame([10] * 6, [120] * 6, frame_s=0.04) == (60,) * 6
    assert p.slew_us_per_frame([50] * 6, [1e6] * 6) == (65535,) * 6
    assert p.SlewConfig(p.slew_us_per_frame([10] * 6, [120] * 6)).us_per_frame == (30,) * 6


@pytest.mark.parametrize(
    "args",
    [
        ([10] * 5, [120] * 6),
        ([10] * 6, [120] * 5),
        ([10] * 6, [120, 120, 120, 120, 120, -1]),
        ([10] * 6, [120, 120, 120, 120, 120, float("nan")]),
        ([10, 10, 10, 10, 10, 0], [120] * 6),
    ],
)
def test_slew_us_per_frame_refuses_nonsense(args):
    with pytest.raises(ValueError):
        p.slew_us_per_frame(*args)


@pytest.mark.parametrize(
    "build",
    [
        lambda: p.SetTargets((1500,) * 5, 0),
        lambda: p.SetTargets((1500,) * 6, 70000),
        lambda: p.SetTargets((1500, 1500, 1500, 1500, 1500, -1), 0),
        lambda: p.WatchdogConfig(-5),
        lambda: p.Nak(300),
        lambda: p.SlewConfig((20,) * 5),
        lambda: p.SlewConfig((20, 20, 20, 20, 20, 70000)),
        lambda: p.Status((1500,) * 6, (1500,) * 6, 0, 0, 0, 0, 0, 0, 0, (1, 1, 0), seq_ref=256),
    ],
)
def test_messages_refuse_values_the_wire_cannot_carry(build):
    with pytest.raises(ValueError):
        build()


@settings(deadline=None)  # a loaded CI machine must not turn slowness into failures
@given(frames)
def test_decode_of_encode_is_identity(frame):
    decoder = p.FrameDecoder()
    assert decoder.feed(p.encode(frame.message, frame.seq)) == [frame]
    assert decoder.stats.dropped == 0 and decoder.stats.noise_bytes == 0


@settings(deadline=None)  # a loaded CI machine must not turn slowness into failures
@given(st.lists(frames, max_size=8), st.lists(st.integers(0, 10_000), max_size=20))
def test_any_chunking_yields_the_same_frames(items, cuts):
    decoder = p.FrameDecoder()
    assert feed_in_chunks(decoder, encode_all(items), cuts) == items
    assert decoder.stats.frames == len(items)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=30))
def test_arbitrary_bytes_never_raise(data, cuts):
    decoder = p.FrameDecoder()
    out = feed_in_chunks(decoder, data, cuts)
    assert all(isinstance(f, p.Frame) for f in out)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(frames, min_size=1, max_size=6),
    st.data(),
)
def test_a_corrupted_frame_is_counted_and_dropped_and_its_neighbours_survive(items, data):
    victim = data.draw(st.integers(0, len(items) - 1))
    encoded = [p.encode(f.message, f.seq) for f in items]
    wire = bytearray(encoded[victim])
    position = data.draw(st.integers(0, len(wire) - 1))
    flip = data.draw(st.integers(1, 255))
    wire[position] ^= flip
    # Pad with a byte that is not a sync so a truncated/garbled frame cannot pull in its neighbour's
    # bytes: a real link does that (and the transport retries), this test checks detection itself.
    stream = b"".join(encoded[:victim]) + bytes(wire) + b"\x00" * 60 + b"".join(encoded[victim + 1 :])
    decoder = p.FrameDecoder()
    out = decoder.feed(stream)
    expected = items[:victim] + items[victim + 1 :]
    assert out == expected, "the corrupted frame must never be delivered, the others always"
    stats = decoder.stats
    if position == 0:
        # A corrupted sync byte turns the whole frame into noise (the transport's ack timeout catches it).
        assert stats.noise_bytes >= len(wire)
    else:
        assert stats.dropped >= 1


def test_a_corrupted_length_does_not_swallow_the_next_frame():
    good = p.encode(p.SetTargets((1000, 1100, 1200, 1300, 1400, 1500), 20), 1)
    nxt = p.encode(p.SetTargets((2000,) * 6, 40), 2)
    bad = bytearray(good)
    bad[1] = 40  # claims a 40-byte payload: the decoder will read into the next frame
    decoder = p.FrameDecoder()
    out = decoder.feed(bytes(bad) + nxt + b"\x00" * 40)
    assert [f.seq for f in out] == [2]
    assert decoder.stats.crc_errors == 1


def test_expire_gives_up_a_truncated_frame_and_finds_the_one_it_hid():
    good = p.encode(p.Ack(), 5)
    grown = bytearray(p.encode(p.Heartbeat(), 4))
    grown[1] = 30  # waits for 30 payload bytes; the ACK behind it is swallowed into the wait
    decoder = p.FrameDecoder()
    assert decoder.feed(bytes(grown) + good) == []
    assert decoder.partial
    assert decoder.expire() == [p.Frame(5, p.Ack())]
    assert decoder.stats.truncated == 1 and not decoder.partial


def test_an_oversized_length_is_a_length_error():
    decoder = p.FrameDecoder()
    assert decoder.feed(bytes([p.SYNC, p.MAX_PAYLOAD + 1, 0, 0]) + p.encode(p.Heartbeat(), 9)) == [
        p.Frame(9, p.Heartbeat())
    ]
    assert decoder.stats.length_errors == 1


def test_unknown_type_and_wrong_payload_size_are_counted_even_with_a_good_crc():
    def raw(seq: int, type_byte: int, payload: bytes) -> bytes:
        body = bytes([len(payload), seq, type_byte]) + payload
        crc = p.crc16_ccitt(body)
        return bytes([p.SYNC]) + body + bytes([crc & 0xFF, crc >> 8])

    decoder = p.FrameDecoder()
    out = decoder.feed(raw(1, 0x42, b"") + raw(2, p.MsgType.SET_TARGETS, b"\x01\x02") + raw(3, 0x80, b""))
    assert out == [p.Frame(3, p.Ack())]
    assert decoder.stats.type_errors == 1 and decoder.stats.payload_errors == 1


def test_random_line_noise_between_frames_is_survived():
    rng = random.Random(4)
    items = [p.Frame(i, p.SetTargets(tuple(rng.randrange(500, 2500) for _ in range(6)), i)) for i in range(1, 40)]
    stream = bytearray()
    for f in items:
        stream += bytes(rng.randrange(0, 0x80) for _ in range(rng.randrange(0, 5)))  # ASCII-range noise
        stream += p.encode(f.message, f.seq)
    decoder = p.FrameDecoder()
    assert feed_in_chunks(decoder, bytes(stream), [rng.randrange(0, len(stream)) for _ in range(50)]) == items


@settings(max_examples=300, deadline=None)
@given(st.lists(frames, min_size=2, max_size=6), st.data())
def test_a_corrupted_frame_glued_to_its_neighbours_costs_only_itself(items, data):
    # No padding this time: a corrupted length makes the decoder read into the next frame, and the rescan
    # from the byte after the bad sync must still find every other frame.
    victim = data.draw(st.integers(0, len(items) - 1))
    encoded = [bytearray(p.encode(f.message, f.seq)) for f in items]
    position = data.draw(st.integers(1, len(encoded[victim]) - 1))
    encoded[victim][position] ^= data.draw(st.integers(1, 255))
    stream = b"".join(bytes(e) for e in encoded)
    decoder = p.FrameDecoder()
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=10))
    out = feed_in_chunks(decoder, stream, cuts)
    # A length corrupted upward may wait for bytes that never come: the line going quiet ends that wait.
    while decoder.partial:
        out += decoder.expire()
    assert out == items[:victim] + items[victim + 1 :]
    assert decoder.stats.dropped >= 1
