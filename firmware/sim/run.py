#!/usr/bin/env python3
"""gpsim scenarios for the PIC18F452 firmware (make -C firmware sim).

Each scenario boots the real armfw.cod in gpsim 0.31 at 40 MHz with a usart
module on RC6/RC7, sends bytes at line rate, and asserts on the LATB edge
log (servo pulses, cycle exact: 1 cycle = 0.1 us) and the bytes written to
TXREG (replies).  Prints one line per check and ends with exactly
"N passed, N failed"; exits 1 on any failure.  Python 3 stdlib only.

Pulse widths are asserted exact on a quiet bus only: gpsim does not let the
high-priority servo interrupt preempt the low-priority USART interrupt (real
PIC18 silicon does), so under traffic edges slip by up to the USART ISR
length in the simulator.  See firmware/pic/README.md.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gpsimlib import (Scenario, frame, u16, parse_frames, CYCLES_PER_MS,  # noqa: E402
                      CYCLES_PER_US, FRAME_CYCLES, crc16_ccitt_false, read_eeprom_hex, write_eeprom_hex)

MSG_SET, MSG_STOP, MSG_LIMP, MSG_STATUS_REQ, MSG_HB, MSG_WD, MSG_SLEW = 1, 2, 3, 4, 5, 6, 7
MSG_LIMITS_REQ, MSG_LIMITS_SET = 8, 9
MSG_ACK, MSG_NAK, MSG_STATUS, MSG_LIMITS = 0x80, 0x81, 0x82, 0x83
NAK_STALE, NAK_LIMITS = 6, 7
STATUS_REPLY = 6 + 46           # bytes of a STATUS frame on the wire
LIMITS_REPLY = 6 + 26
MS = CYCLES_PER_MS


class Checks:
    def __init__(self):
        self.passed = self.failed = 0

    def check(self, name, ok, detail=""):
        if ok:
            self.passed += 1
        else:
            self.failed += 1
        print("%s %s%s" % ("PASS" if ok else "FAIL", name, (": " + detail) if detail else ""))
        sys.stdout.flush()
        return ok


def group(widths, t=None):
    s = "".join("#%dP%d" % (ch, w) for ch, w in enumerate(widths) if w is not None)
    return s + ("T%d" % t if t is not None else "") + "\r"


def status_outputs(payload):
    return [payload[2 * i] | payload[2 * i + 1] << 8 for i in range(6)]


def last_frame_widths(res, c0, c1):
    rows = res.widths_per_frame(c0, c1)
    return rows[-1][1] if rows else None


# ---------------------------------------------------------------- scenarios

def sc_boot(ctx, C):
    s = ctx.scenario("boot")
    s.wait_ms(120)
    r = s.run()
    C.check("boot: outputs stay off until the first valid motion command",
            not any(v & 0x3F for c, v in r.latb), "LATB writes: %d" % len(r.latb))
    writes = [c for c, v in r.latb][1:]      # [0] is pwm_init clearing LATB
    gaps = sorted(set(b - a for a, b in zip(writes, writes[1:])))
    C.check("boot: frame timer runs (ISR writes every 5 ms)", gaps == [50000], "gaps %s" % gaps[:4])


def sc_pulses(ctx, C):
    sets = [
        [500, 1000, 1500, 2000, 2500, 1234],
        [2500, 500, 1234, 1500, 1000, 2000],
        [1777, 2222, 600, 900, 2400, 1500],
        [1500, 1503, 1505, 1507, 1520, 1600],     # edges closer than one ISR: spin path
        [1000, 1000, 1001, 2499, 2500, 1011],     # coincident and 1 us apart
    ]
    s = ctx.scenario("pulses", watch=("_pwm_ptrh",))
    s.wait_ms(5)
    windows = []
    for ws in sets:
        s.send(group(ws))
        s.after(60)                          # reply-free line, two frames to settle
        t0 = s.now
        s.wait_ms(100)                       # five frames on a quiet bus
        windows.append((ws, t0, s.now))
    t_st, _ = s.send(frame(7, MSG_STATUS_REQ))
    s.after(20, STATUS_REPLY)
    r = s.run()
    all_starts = []
    for i, (ws, t0, t1) in enumerate(windows):
        p = r.pulses(t0, t1)
        worst, n, detail = 0, 0, []
        for ch in range(6):
            errs = [wid - ws[ch] * CYCLES_PER_US for _, wid in p[ch]]
            n += len(errs)
            if errs:
                e = max(errs, key=abs)
                worst = max(worst, abs(e))
                detail.append("ch%d %d%+.1f" % (ch, ws[ch], e / 10.0))
        tight = i < 3
        limit = 1 if tight else 10           # cycles: 0.1 us, or 1 us for near-equal widths
        C.check("pulses set %d exact to %s us on all six channels" % (i + 1, "0.1" if tight else "1"),
                n >= 24 and worst <= limit,
                "%d pulses, worst %.1f us (%s)" % (n, worst / 10.0, ", ".join(detail)))
        all_starts += r.frame_starts(t0, t1)
    periods = sorted(set(b - a for a, b in zip(all_starts, all_starts[1:]) if b - a < 2 * FRAME_CYCLES))
    C.check("frame period 20.000 ms", periods == [FRAME_CYCLES],
            "periods (cycles) %s" % periods)
    # servo ISR length: vector -> edge write is goto + movff (4 cycles), the
    # pointer store is 8 cycles before the end of retfie FAST
    t0, t1 = windows[0][1], windows[2][2]
    ptr = [c for c, v in r.other.get("_pwm_ptrh", []) if t0 <= c < t1]
    edges = [c for c, v in r.latb if t0 <= c < t1]
    lens = []
    for e in edges:
        nxt = [p for p in ptr if p > e]
        if nxt:
            lens.append(4 + (nxt[0] - e) + 8)
    C.check("servo ISR (compare-fired, no close edges) fits its budget of 60 cycles",
            lens and max(lens) <= 60,
            "%s cycles from vector to the end of retfie (+3-4 latency)" %
            sorted(set(lens)))
    fr, _ = parse_frames(r.tx_between(t_st))
    st = [f for f in fr if f[1] == MSG_STATUS and f[0] == 7 and f[3]]
    C.check("STATUS reports the pulses on the pins",
            len(st) == 1 and status_outputs(st[0][2]) == sets[-1],
            "status %s" % (status_outputs(st[0][2]) if st else fr))


def sc_ramp(ctx, C):
    start = [1000, 1000, 1000, 1000, 1000, 1000]
    goal = [2000, 1500, 500, 2500, 1200, 1000]
    s = ctx.scenario("ramp")
    s.wait_ms(5)
    s.send(group(start))
    s.after(100)
    _, t_cmd = s.send(group(goal, t=1000))
    s.after(300)
    t_q1 = s.now
    s.send("Q\r")
    s.after(1100)
    t_q2 = s.now
    s.send("Q\r")
    s.after(100, 1)
    r = s.run()
    rows = r.widths_per_frame(t_cmd - 2 * FRAME_CYCLES, s.now)
    mono, arrive, bad = True, {}, []
    for ch in range(6):
        seq = [row[ch] for _, row in rows if row[ch] is not None]
        d = goal[ch] - start[ch]
        steps = [b - a for a, b in zip(seq, seq[1:])]
        if d > 0 and any(x < 0 for x in steps) or d < 0 and any(x > 0 for x in steps):
            mono = False
            bad.append(ch)
        for i, (c, row) in enumerate(rows):
            if row[ch] is not None and abs(row[ch] - goal[ch]) <= 0.1 and \
                    all(abs(rr[ch] - goal[ch]) <= 0.1 for _, rr in rows[i:] if rr[ch] is not None):
                arrive[ch] = c
                break
    C.check("T-timed move ramps monotonically on every channel", mono and len(rows) > 50,
            "%d frames, non-monotone %s" % (len(rows), bad))
    moving = [ch for ch in range(6) if goal[ch] != start[ch]]
    arr = set(arrive.get(ch) for ch in moving)
    C.check("all channels arrive together", len(arr) == 1 and None not in arr,
            "arrival frames %s" % {ch: arrive.get(ch) for ch in moving})
    if len(arr) == 1 and None not in arr:
        first_move = min(c for c, row in rows
                         if any(row[ch] is not None and row[ch] != start[ch] for ch in moving))
        dur = (arr.pop() - first_move) / MS + 20
        C.check("move takes T=1000 ms (+-20 ms)", abs(dur - 1000) <= 20, "%.0f ms" % dur)
    steps0 = [b[1][0] - a[1][0] for a, b in zip(rows, rows[1:]) if a[1][0] is not None and b[1][0] is not None]
    big = max(abs(x) for x in steps0) if steps0 else 0
    C.check("ramp is linear: 20 us/frame on the 1000 us channel", 19 <= big <= 21 and
            sum(1 for x in steps0 if x != 0) >= 49, "max step %.1f us" % big)
    q1 = r.tx_between(t_q1, t_q2)
    q2 = r.tx_between(t_q2)
    C.check("Q answers '+' while moving", q1 == b"+", repr(q1))
    C.check("Q answers '.' after the move", q2 == b".", repr(q2))


def sc_qp(ctx, C):
    ws = [1230, 2340, 560, 1500, 2500, 505]
    s = ctx.scenario("qp")
    s.wait_ms(5)
    s.send(group(ws))
    s.after(60)
    t_q = s.now
    s.send("QP0 qp1 QP 2QP3QP4QP5\r")
    s.after(20, 6)
    t_v = s.now
    s.send("ver\r")
    s.after(20, 12)
    r = s.run()
    got = r.tx_between(t_q, t_v)
    want = bytes(w // 10 for w in ws)
    C.check("QP answers one byte pulse/10 per channel (free case and spaces)", got == want,
            "got %s want %s" % (list(got), list(want)))
    v = r.tx_between(t_v)
    C.check("VER answers a version line", v.startswith(b"ARMFW ") and v.endswith(b"\r"), repr(v))


def sc_clamp(ctx, C):
    s = ctx.scenario("clamp")
    s.wait_ms(5)
    s.send("#0P100#1P3000#2P499#3P2501#4P65535#5P01501\r")
    s.after(60)
    t0 = s.now
    s.wait_ms(45)
    t1 = s.now
    s.send(frame(1, MSG_SET, u16(50, 9000, 1, 60000, 2600, 400, 0)))
    s.after(60, 6)
    t2 = s.now
    s.wait_ms(45)
    r = s.run()
    w1 = last_frame_widths(r, t0, t1)
    C.check("SSC-32 out-of-range pulses are clamped to 500..2500",
            w1 == [500.0, 2500.0, 500.0, 2500.0, 2500.0, 1501.0], str(w1))
    w2 = last_frame_widths(r, t2, s.now)
    C.check("binary out-of-range pulses are clamped to 500..2500",
            w2 == [500.0, 2500.0, 500.0, 2500.0, 2500.0, 500.0], str(w2))
    fr, _ = parse_frames(r.tx_between(t1, t2))
    C.check("binary SET_TARGETS is ACKed", [(f[0], f[1]) for f in fr] == [(1, MSG_ACK)], str(fr))


def sc_garbage(ctx, C):
    ws = [1100, 1200, 1300, 1400, 1600, 1700]
    s = ctx.scenario("garbage")
    s.wait_ms(5)
    s.send(group(ws))
    s.after(60)
    t_g = s.now
    s.send(b"HELLO\r#9P1500\r#1X\r#2P\r\x01\x02\xff\x80zz\r#3P2000#\x1b\r")
    good = frame(5, MSG_SET, u16(2000, 2000, 2000, 2000, 2000, 2000, 0))
    bad = bytearray(good)
    bad[-1] ^= 0x40                                   # corrupt the CRC
    s.after(20)
    t_b = s.now
    s.send(bytes(bad))
    s.after(20, 7)
    t_b2 = s.now
    flipped = bytearray(good)
    flipped[6] ^= 0x01                                # corrupt a payload byte
    s.send(bytes(flipped))
    s.after(20, 7)
    t_l = s.now
    s.send(b"\xa5\xff\x01\x02")                       # LEN beyond the maximum
    s.after(60, 7)
    t_quiet = s.now
    s.wait_ms(45)
    t_ok = s.now
    s.send(good)
    s.after(80, 6)
    r = s.run()
    C.check("ASCII garbage gets no reply", r.tx_between(t_g, t_b) == b"", repr(r.tx_between(t_g, t_b)))
    for name, a, b in (("corrupted CRC", t_b, t_b2), ("corrupted payload", t_b2, t_l)):
        fr, other = parse_frames(r.tx_between(a, b))
        C.check("%s frame gets NAK CRC with its seq" % name,
                [(f[0], f[1], f[2], f[3]) for f in fr] == [(5, MSG_NAK, b"\x01", True)] and not other,
                "%s %r" % (fr, other))
    fr, other = parse_frames(r.tx_between(t_l, t_quiet))
    C.check("oversized LEN gets NAK LENGTH",
            [(f[1], f[2]) for f in fr] == [(MSG_NAK, b"\x02")], "%s %r" % (fr, other))
    rows = r.widths_per_frame(t_g, t_ok)
    C.check("garbage and corrupted frames change nothing",
            len(rows) >= 7 and all(row == [float(w) for w in ws] for _, row in rows),
            "%d frames, distinct %s" % (len(rows), sorted(set(tuple(row) for _, row in rows))))
    fr, _ = parse_frames(r.tx_between(t_ok))
    w = last_frame_widths(r, t_ok, s.now)
    C.check("the next good frame is ACKed and applied",
            [(f[0], f[1]) for f in fr] == [(5, MSG_ACK)] and w == [2000.0] * 6, "%s %s" % (fr, w))


def sc_watchdog(ctx, C):
    s = ctx.scenario("watchdog")
    s.wait_ms(5)
    s.send(frame(1, MSG_SET, u16(500, 500, 500, 500, 500, 500, 0)))
    s.after(40, 6)
    s.send(frame(2, MSG_WD, u16(200)))
    s.after(10, 6)
    _, t_go = s.send(frame(3, MSG_SET, u16(2500, 2500, 2500, 2500, 2500, 2000, 2000)))
    s.after(700, 6)
    t_st = s.now
    s.send(frame(4, MSG_STATUS_REQ))
    s.after(10, STATUS_REPLY)
    t_hb = s.now
    s.send(frame(5, MSG_HB))
    s.after(10, 6)
    t_st2 = s.now
    s.send(frame(6, MSG_STATUS_REQ))
    s.after(20, STATUS_REPLY)
    r = s.run()
    rows = r.widths_per_frame(t_go, s.now)
    ch0 = [(c, row[0]) for c, row in rows]
    last_change = None
    for (c0, a), (c1, b) in zip(ch0, ch0[1:]):
        if a != b:
            last_change = c1
    held = ch0[-1][1] if ch0 else None
    after = (last_change - t_go) / MS if last_change else None   # t_go: last byte of the last frame in
    C.check("watchdog stops motion after its 200 ms timeout",
            held is not None and 500 < held < 2500 and after is not None and 180 <= after <= 260,
            "held at %s us, last change %.0f ms after the last frame" % (held, after or -1))
    fr, _ = parse_frames(r.tx_between(t_st, t_hb))
    st = [f for f in fr if f[1] == MSG_STATUS]
    flags = st[0][2][24] if st else None
    C.check("STATUS reports the watchdog tripped", flags is not None and flags & 0x0C == 0x0C,
            "flags %s" % flags)
    fr, _ = parse_frames(r.tx_between(t_st2))
    st = [f for f in fr if f[1] == MSG_STATUS]
    flags2 = st[0][2][24] if st else None
    C.check("the next valid frame clears the trip without moving",
            flags2 is not None and not flags2 & 0x08 and rows and rows[-1][1][0] == held,
            "flags %s, ch0 %s" % (flags2, rows[-1][1][0] if rows else None))


def ring_fill(r, c0, c1):
    """largest RX ring fill (bytes received, not yet given to the core) in [c0, c1)"""
    ev = sorted([(c, "h", v) for c, v in r.other.get("_rx_head", [])] +
                [(c, "t", v) for c, v in r.other.get("_rx_tail", [])])
    h = t = 0
    best = 0
    for c, k, v in ev:
        if k == "h":
            h = v
        else:
            t = v
        if c0 <= c < c1:
            best = max(best, (h - t) & 0xFF)
    return best


def sc_burst(ctx, C):
    s = ctx.scenario("burst", watch=("_rx_head", "_rx_tail", "_uart_rx_overflows"))
    s.wait_ms(5)
    s.send(group([1500] * 6))
    s.after(40)
    n = 80
    t0 = s.now
    data = b"".join(frame(i, MSG_HB) for i in range(n))
    _, t_end = s.send(data)
    s.after(30, 12)
    t1 = s.now
    lines = 40
    text = b"".join(b"#%dP%dQP%d\r" % (i % 6, 1000 + 10 * i, i % 6) for i in range(lines))
    _, t_end2 = s.send(text)
    s.after(30, 4)
    t2 = s.now
    s.send(frame(200, MSG_STATUS_REQ))
    s.after(20, STATUS_REPLY)
    r = s.run()
    fr, other = parse_frames(r.tx_between(t0, t1))
    seqs = [f[0] for f in fr if f[1] == MSG_ACK and f[3]]
    C.check("burst of %d back-to-back binary frames: every one ACKed in order" % n,
            seqs == list(range(n)) and not other,
            "%d bytes in %.1f ms, %d ACKs" % (len(data), (t_end - t0) / MS, len(seqs)))
    got = r.tx_between(t1, t2)
    want = bytes((1000 + 10 * i) // 10 for i in range(lines))
    C.check("burst of %d back-to-back SSC-32 lines: every move applied and answered" % lines,
            got == want, "%d bytes in %.1f ms, %d replies" % (len(text), (t_end2 - t1) / MS, len(got)))
    fr, _ = parse_frames(r.tx_between(t2))
    st = [f for f in fr if f[1] == MSG_STATUS]
    errs = None
    if st:
        p = st[0][2]
        errs = [p[27 + 2 * i] | p[28 + 2 * i] << 8 for i in range(4)]  # frames_ok.., ascii_errors
    C.check("no receive errors counted", errs is not None and errs[1:] == [0, 0, 0], "counters %s" % errs)
    fill = ring_fill(r, t0, t2)
    ovf = [c for c, v in r.other.get("_uart_rx_overflows", []) if c >= t0]
    C.check("RX ring never overflows during the bursts", not ovf and fill < 128,
            "max fill %d of 128 bytes, %d overflow writes" % (fill, len(ovf)))


def sc_seq_slew(ctx, C):
    """The sequence rule refuses an older SET_TARGETS; the slew limit shapes a jump."""
    limits = [20, 10, 0, 20, 20, 20]
    start = [1200] * 6
    goal = [2000, 1600, 2000, 2000, 2000, 2000]
    s = ctx.scenario("seq_slew")
    s.wait_ms(5)
    s.send(frame(10, MSG_SET, u16(*[1000] * 6, 0)))
    s.after(40, 6)
    s.send(frame(12, MSG_SET, u16(*start, 0)))
    s.after(10, 6)
    t_old = s.now
    s.send(frame(11, MSG_SET, u16(*[1800] * 6, 0)))      # older, arrives after the newer one
    s.after(10, 7)
    t_quiet = s.now
    s.wait_ms(60)
    t_slew = s.now
    s.send(frame(13, MSG_SLEW, u16(*limits)))
    s.after(10, 6)
    _, t_jump = s.send(frame(14, MSG_SET, u16(*goal, 0)))  # a jump: move_ms 0
    s.after(5, 6)                                         # ACKed about 2 ms after its last byte
    t_ramp = s.now                                        # the bus is quiet from here on
    s.wait_ms(900)
    t_st = s.now
    s.send(frame(15, MSG_STATUS_REQ))
    s.after(20, STATUS_REPLY)
    r = s.run()
    fr, other = parse_frames(r.tx_between(t_old, t_quiet))
    C.check("an older SET_TARGETS after a newer one gets NAK STALE",
            [(f[0], f[1], f[2], f[3]) for f in fr] == [(11, MSG_NAK, bytes([NAK_STALE]), True)] and not other,
            "%s %r" % (fr, other))
    rows = r.widths_per_frame(t_quiet, t_slew)
    C.check("... and is not applied: the newer targets stay on the pins",
            len(rows) >= 2 and all(row == [float(w) for w in start] for _, row in rows),
            "%d frames, distinct %s" % (len(rows), sorted(set(tuple(row) for _, row in rows))))
    fr, _ = parse_frames(r.tx_between(t_slew, t_ramp))
    C.check("SLEW_CFG and the jump are ACKed", [(f[0], f[1]) for f in fr] == [(13, MSG_ACK), (14, MSG_ACK)],
            "%s (%.1f..%.1f ms)" % (fr, t_slew / MS, t_ramp / MS))
    rows = r.widths_per_frame(t_ramp, t_st)
    steps = {ch: [b[1][ch] - a[1][ch] for a, b in zip(rows, rows[1:])] for ch in range(6)}
    worst = {ch: max(abs(x) for x in steps[ch]) if steps[ch] else None for ch in range(6)}
    C.check("the jump is a ramp: no step above the slow channels' limits (20, 10 us/frame)",
            all(worst[ch] is not None and worst[ch] <= limits[ch] + 0.1 for ch in (0, 1, 3, 4, 5)),
            "largest step per channel %s us" % worst)
    moving = [sum(1 for x in steps[ch] if x != 0) for ch in range(6)]
    C.check("the group takes 800 us / 20 us = 40 frames on every channel, the unlimited one too",
            moving == [40] * 6 and worst[0] == 20.0 and worst[1] == 10.0 and worst[2] == 20.0,
            "frames with a change per channel %s, largest steps %s" % (moving, worst))
    C.check("every channel arrives at its target", rows and rows[-1][1] == [float(w) for w in goal],
            str(rows[-1][1] if rows else None))
    fr, _ = parse_frames(r.tx_between(t_st))
    st = [f for f in fr if f[1] == MSG_STATUS and f[3]]
    ref = st[0][2][40] | st[0][2][41] << 8 if st and len(st[0][2]) >= 42 else None
    C.check("STATUS reports the sequence reference (the newest applied SET_TARGETS)", ref == 14,
            "seq_ref %s" % ref)


COMPILED = ([500] * 6, [2500] * 6)
NARROW = ([900, 800, 700, 1000, 600, 1100], [2100, 2200, 2300, 2000, 2400, 1900])


def limits_payload(mins, maxs):
    return u16(*[v for pair in zip(mins, maxs) for v in pair])


def limits_reply(r, c0, c1, seq):
    """(origin, mins, maxs) of the LIMITS reply to seq in [c0, c1), or None."""
    fr, _ = parse_frames(r.tx_between(c0, c1))
    for fseq, typ, payload, ok in fr:
        if fseq == seq and typ == MSG_LIMITS and ok and len(payload) == 26:
            v = [payload[2 + 2 * i] | payload[3 + 2 * i] << 8 for i in range(12)]
            return payload[1], v[0::2], v[1::2]
    return None


def boot_and_clamp(s):
    """Ask for the limits in force, then command 500 and 2500 us: the pins show the window."""
    s.wait_ms(5)
    t0 = s.now
    s.send(frame(1, MSG_LIMITS_REQ, b"\x00"))
    s.after(10, LIMITS_REPLY)
    t1 = s.now
    s.send(frame(2, MSG_SET, u16(*[500] * 6, 0)))
    s.after(30, 6)
    t2 = s.now
    s.wait_ms(45)
    t3 = s.now
    s.send(frame(3, MSG_SET, u16(*[2500] * 6, 0)))
    s.after(30, 6)
    t4 = s.now
    s.wait_ms(45)
    return t0, t1, t2, t3, t4


def sc_eeprom(ctx, C):
    """Limits written to the data EEPROM survive a power cycle; a corrupt or blank image falls back."""
    image = os.path.join(ctx.args.build, "sim", "eeprom-written.hex")
    s = ctx.scenario("eeprom_write")
    s.eeprom_out = image
    s.wait_ms(5)
    t0 = s.now
    s.send(frame(1, MSG_LIMITS_REQ, b"\x00"))
    s.after(10, LIMITS_REPLY)
    t1 = s.now
    _, t_sent = s.send(frame(2, MSG_LIMITS_SET, limits_payload(*NARROW)))
    s.after(300, 6)                     # 28 EEPROM bytes to write
    t2 = s.now
    s.send(frame(3, MSG_LIMITS_REQ, b"\x00"))
    s.after(10, LIMITS_REPLY)
    t3 = s.now
    wide = (list(NARROW[0]), list(NARROW[1]))
    wide[1][4] = 2501
    s.send(frame(4, MSG_LIMITS_SET, limits_payload(*wide)))
    s.after(20, 7)
    r = s.run()
    C.check("gpsim's blank EEPROM (0x00) gives the compiled table", limits_reply(r, t0, t1, 1) == (0,) + COMPILED,
            str(limits_reply(r, t0, t1, 1)))
    fr, _ = parse_frames(r.tx_between(t1, t2))
    acks = [c for c, b in r.tx if t_sent <= c < t2]
    C.check("LIMITS_SET is ACKed once the EEPROM is written", [(f[0], f[1]) for f in fr] == [(2, MSG_ACK)],
            "%s, ACK %.1f ms after the frame" % (fr, (acks[0] - t_sent) / MS if acks else -1))
    C.check("LIMITS reads back the new limits, from the EEPROM", limits_reply(r, t2, t3, 3) == (1,) + NARROW,
            str(limits_reply(r, t2, t3, 3)))
    fr, _ = parse_frames(r.tx_between(t3))
    C.check("a limit wider than the compiled bounds: NAK LIMITS", [(f[0], f[1], f[2]) for f in fr] ==
            [(4, MSG_NAK, bytes([NAK_LIMITS]))], str(fr))
    data = read_eeprom_hex(image) if os.path.exists(image) else b""
    C.check("the EEPROM holds layout 1, 6 channels, the limits and their CRC",
            data[:2] == b"\x01\x06" and data[2:26] == limits_payload(*NARROW) and
            data[26] | data[27] << 8 == crc16_ccitt_false(data[:26]), data[:28].hex())

    s = ctx.scenario("eeprom_reboot")      # a power cycle: a new run with the image carried over
    s.eeprom_in = image
    t0, t1, t2, t3, t4 = boot_and_clamp(s)
    r = s.run()
    C.check("after a power cycle the limits come back from the EEPROM", limits_reply(r, t0, t1, 1) == (1,) + NARROW,
            str(limits_reply(r, t0, t1, 1)))
    w_lo, w_hi = last_frame_widths(r, t2, t3), last_frame_widths(r, t4, s.now)
    C.check("... and every pulse is clamped to them", w_lo == [float(v) for v in NARROW[0]] and
            w_hi == [float(v) for v in NARROW[1]], "%s %s" % (w_lo, w_hi))

    for name, damage in (("corrupt", lambda d: d[:7] + bytes([d[7] ^ 0x10]) + d[8:]),
                         ("blank", lambda d: b"\xff" * 256)):
        path = os.path.join(ctx.args.build, "sim", "eeprom-%s.hex" % name)
        write_eeprom_hex(path, damage(data or bytes(256)))
        s = ctx.scenario("eeprom_" + name)
        s.eeprom_in = path
        t0, t1, t2, t3, t4 = boot_and_clamp(s)
        r = s.run()
        w_lo, w_hi = last_frame_widths(r, t2, t3), last_frame_widths(r, t4, s.now)
        C.check("a %s EEPROM falls back to the compiled table (500..2500 on the pins)" % name,
                limits_reply(r, t0, t1, 1) == (0,) + COMPILED and w_lo == [500.0] * 6 and w_hi == [2500.0] * 6,
                "%s %s %s" % (limits_reply(r, t0, t1, 1), w_lo, w_hi))


SCENARIOS = [sc_boot, sc_pulses, sc_ramp, sc_qp, sc_clamp, sc_garbage, sc_watchdog, sc_burst, sc_seq_slew,
             sc_eeprom]


class Ctx:
    def __init__(self, args):
        self.args = args

    def scenario(self, name, watch=()):
        return Scenario(name, os.path.join(self.args.build, "armfw.cod"),
                        os.path.join(self.args.build, "sim"), baud=self.args.baud, gpsim=self.args.gpsim,
                        watch=watch)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", required=True, help="dir holding armfw.cod")
    ap.add_argument("--gpsim", default="gpsim")
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("only", nargs="*", help="scenario names (default: all)")
    args = ap.parse_args()
    ctx, C = Ctx(args), Checks()
    for sc in SCENARIOS:
        name = sc.__name__[3:]
        if args.only and name not in args.only:
            continue
        try:
            sc(ctx, C)
        except Exception as e:          # a broken run is a failure, not a crash
            C.check("%s: scenario ran" % name, False, "%s: %s" % (type(e).__name__, e))
    print("%d passed, %d failed" % (C.passed, C.failed))
    return 1 if C.failed else 0


if __name__ == "__main__":
    sys.exit(main())
