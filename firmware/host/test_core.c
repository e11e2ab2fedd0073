/*
 * test_core.c - host unit tests of the portable firmware core.
 *
 * Everything goes through the public API of core.h (bytes in, ticks, pulses
 * out, reply bytes captured from hal_tx_byte), so these tests hold for the
 * PIC build too. Binary frames are built here with an independent CRC so the
 * core's CRC is checked against a second implementation.
 */
#include <stdint.h>
#include <string.h>

#include "../src/core/core.h"
#include "../src/core/crc16.h"
#include "../src/core/limits.h"
#include "test_util.h"

/* ---- harness ---- */

static uint8_t tx[8192];
static unsigned tx_len;

void hal_tx_byte(uint8_t b)
{
    if (tx_len < sizeof tx)
        tx[tx_len++] = b;
}

static void reset(void)
{
    core_init();
    tx_len = 0;
}

static void feed(const uint8_t *b, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; i++)
        core_rx_byte(b[i]);
}

static void send(const char *s) { feed((const uint8_t *)s, (unsigned)strlen(s)); }

static void ticks(unsigned n)
{
    while (n--)
        core_frame_tick();
}

/* reference CRC-16/CCITT-FALSE, written differently from the core's */
static uint16_t ref_crc(const uint8_t *p, unsigned n)
{
    uint16_t crc = 0xFFFF;
    unsigned i, bit;
    for (i = 0; i < n; i++)
        for (bit = 0; bit < 8; bit++) {
            unsigned in = (p[i] >> (7 - bit)) & 1u;
            unsigned top = (crc >> 15) & 1u;
            crc = (uint16_t)(crc << 1);
            if (in ^ top)
                crc ^= 0x1021;
        }
    return crc;
}

static unsigned make_frame(uint8_t *out, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint16_t crc;
    out[0] = 0xA5;
    out[1] = len;
    out[2] = seq;
    out[3] = type;
    if (len)
        memcpy(out + 4, payload, len);
    crc = ref_crc(out + 1, (unsigned)len + 3u);
    out[4 + len] = (uint8_t)crc;
    out[5 + len] = (uint8_t)(crc >> 8);
    return (unsigned)len + 6u;
}

static void send_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t f[64];
    feed(f, make_frame(f, seq, type, payload, len));
}

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static void set_targets(uint8_t seq, const uint16_t pw[6], uint16_t ms)
{
    uint8_t p[14];
    int i;
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, pw[i]);
    put16(p + 12, ms);
    send_frame(seq, 0x01, p, 14);
}

static void set_all(uint8_t seq, uint16_t pw, uint16_t ms)
{
    uint16_t v[6];
    int i;
    for (i = 0; i < 6; i++)
        v[i] = pw;
    set_targets(seq, v, ms);
}

static void slew_cfg(uint8_t seq, const uint16_t us[6])
{
    uint8_t p[12];
    int i;
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, us[i]);
    send_frame(seq, 0x07, p, 12);
}

static void slew_all(uint8_t seq, uint16_t us)
{
    uint16_t v[6];
    int i;
    for (i = 0; i < 6; i++)
        v[i] = us;
    slew_cfg(seq, v);
}

/* Is tx[at..] a well formed board frame of this seq/type? Returns its payload length or -1. */
static int reply_at(unsigned at, uint8_t seq, uint8_t type)
{
    uint8_t len;
    if (tx_len < at + 6 || tx[at] != 0xA5)
        return -1;
    len = tx[at + 1];
    if (tx_len < at + len + 6u || tx[at + 2] != seq || tx[at + 3] != type)
        return -1;
    if (get16(tx + at + 4 + len) != ref_crc(tx + at + 1, (unsigned)len + 3u))
        return -1;
    return len;
}

static int is_ack(unsigned at, uint8_t seq) { return reply_at(at, seq, 0x80) == 0; }

static int is_nak(unsigned at, uint8_t seq, uint8_t reason)
{
    return reply_at(at, seq, 0x81) == 1 && tx[at + 4] == reason;
}

struct status {
    uint16_t pulse[6], target[6];
    uint8_t flags;
    uint16_t wd_ms, frames_ok, crc_errors, other_errors, ascii_errors, frame_count;
    uint8_t ver[3];
    uint16_t seq_ref; /* 0xFFFF: none */
};

static struct status st;

/* Ask for STATUS with this SEQ and decode it into st; returns 1 when a valid
 * STATUS came back. (A STATUS_REQ is a frame like any other to the sequence
 * rule: the sequence tests choose its SEQ.) */
static int status_at(uint8_t seq)
{
    unsigned at = tx_len;
    const uint8_t *p;
    int i;
    send_frame(seq, 0x04, NULL, 0);
    if (reply_at(at, seq, 0x82) != 42)
        return 0;
    p = tx + at + 4;
    for (i = 0; i < 6; i++) {
        st.pulse[i] = get16(p + 2 * i);
        st.target[i] = get16(p + 12 + 2 * i);
    }
    st.flags = p[24];
    st.wd_ms = get16(p + 25);
    st.frames_ok = get16(p + 27);
    st.crc_errors = get16(p + 29);
    st.other_errors = get16(p + 31);
    st.ascii_errors = get16(p + 33);
    st.frame_count = get16(p + 35);
    memcpy(st.ver, p + 37, 3);
    st.seq_ref = get16(p + 40);
    tx_len = at; /* the status reply is not part of what the test looks at */
    return 1;
}

static int get_status(void) { return status_at(0xEE); }

/* ---- tests ---- */

static void test_crc_check_value(void)
{
    const char *s = "123456789";
    uint16_t crc = CRC16_INIT;
    unsigned i;
    for (i = 0; i < 9; i++)
        crc = crc16_update(crc, (uint8_t)s[i]);
    CHECK_EQ(crc, 0x29B1);
    CHECK_EQ(ref_crc((const uint8_t *)s, 9), 0x29B1);
}

static void test_boot_outputs_off_at_park(void)
{
    int ch;
    reset();
    ticks(10);
    for (ch = 0; ch < 6; ch++)
        CHECK_EQ(core_pulse_us((uint8_t)ch), 0);
    CHECK_EQ(core_pulse_us(6), 0);
    CHECK(get_status());
    CHECK_EQ(st.flags, 0x10);
    CHECK_EQ(st.frame_count, 10);
    CHECK(st.ver[0] == 1 && st.ver[1] == 1 && st.ver[2] == 0);
    /* the first command starts the output from park: a ramp begins at 1500 */
    send("#3P1700T100\r");
    CHECK_EQ(core_pulse_us(3), 1500);
    ticks(1);
    CHECK_EQ(core_pulse_us(3), 1540);
    CHECK_EQ(core_pulse_us(2), 0);
    CHECK(get_status());
    CHECK_EQ(st.flags, 0x03); /* moving, started */
}

static void test_ascii_jump_and_clamp(void)
{
    reset();
    send("#0P1200\r");
    CHECK_EQ(core_pulse_us(0), 1200);
    send("#0P3000\r#1P100\r#2P99999\r#3P500\r#4P2500\r#5P1\r");
    CHECK_EQ(core_pulse_us(0), 2500);
    CHECK_EQ(core_pulse_us(1), 500);
    CHECK_EQ(core_pulse_us(2), 2500);
    CHECK_EQ(core_pulse_us(3), 500);
    CHECK_EQ(core_pulse_us(4), 2500);
    CHECK_EQ(core_pulse_us(5), 500);
    CHECK_EQ(tx_len, 0);
}

static void test_binary_clamp_and_limp(void)
{
    uint16_t v[6] = { 0, 1, 499, 2501, 65535, 1500 };
    reset();
    set_targets(1, v, 0);
    CHECK(is_ack(0, 1));
    CHECK_EQ(core_pulse_us(0), 0);
    CHECK_EQ(core_pulse_us(1), 500);
    CHECK_EQ(core_pulse_us(2), 500);
    CHECK_EQ(core_pulse_us(3), 2500);
    CHECK_EQ(core_pulse_us(4), 2500);
    CHECK_EQ(core_pulse_us(5), 1500);
    CHECK(get_status());
    CHECK_EQ(st.target[3], 2500);
    CHECK_EQ(st.target[0], 0);
    CHECK_EQ(st.flags, 0x02);
}

static void test_group_slowest_wins(void)
{
    int k;
    reset();
    send("#0P1500 #1P1500\r");
    /* ch1: 1000 us at 500 us/s = 2 s = 100 frames, beats T1000 and ch0 */
    send("#0P1000 #1P2500S500 T1000\r");
    ticks(50);
    CHECK_EQ(core_pulse_us(0), 1250);
    CHECK_EQ(core_pulse_us(1), 2000);
    ticks(49);
    CHECK(core_pulse_us(0) > 1000 && core_pulse_us(1) < 2500);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1000);
    CHECK_EQ(core_pulse_us(1), 2500);
    /* T slower than S: T wins */
    send("#0P1100S1000 T2000\r"); /* S alone would take 100 ms */
    for (k = 0; k < 99; k++)
        core_frame_tick();
    CHECK(core_pulse_us(0) < 1100);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1100);
    /* S alone (no T): rounded up to whole frames, 333 us at 1000 us/s = 333 ms = 17 frames */
    send("#2P1500\r#2P1833S1000\r");
    ticks(16);
    CHECK(core_pulse_us(2) < 1833);
    ticks(1);
    CHECK_EQ(core_pulse_us(2), 1833);
    /* S0 means no limit: jumps */
    send("#2P900S0\r");
    CHECK_EQ(core_pulse_us(2), 900);
}

static void test_linear_interpolation_exact(void)
{
    int k;
    int ok = 1;
    reset();
    send("#0P1500 #1P1500\r");
    send("#0P2499 #1P500 T140\r"); /* 7 frames: +999 and -1000 */
    for (k = 1; k <= 7; k++) {
        core_frame_tick();
        if (core_pulse_us(0) != 1500 + (999 * k) / 7)
            ok = 0;
        if (core_pulse_us(1) != 1500 - (1000 * k) / 7)
            ok = 0;
    }
    CHECK(ok);
    CHECK_EQ(core_pulse_us(0), 2499);
    CHECK_EQ(core_pulse_us(1), 500);
    /* binary move: move_ms rounded up to frames (30 ms = 2 frames) */
    set_all(1, 1700, 30);
    ticks(1);
    CHECK_EQ(core_pulse_us(2), 1600);
    ticks(1);
    CHECK_EQ(core_pulse_us(2), 1700);
    CHECK_EQ(core_pulse_us(0), 1700);
    /* a long slow move: 3000 frames, 1 us per 3 frames */
    set_all(2, 2700, 60000); /* clamped to 2500: 800 us over 3000 frames */
    ticks(1500);
    CHECK_EQ(core_pulse_us(0), 2100);
    CHECK_EQ(core_pulse_us(1), 2100);
    ticks(1500);
    CHECK_EQ(core_pulse_us(5), 2500);
}

static void test_q_qp_ver(void)
{
    reset();
    send("Q\r");
    CHECK(tx_len == 1 && tx[0] == '.');
    send("#0P1000 #1P2000 T100\r");
    tx_len = 0;
    send("Q QP0 QP1 qp2\r");
    CHECK_EQ(tx_len, 4);
    CHECK_EQ(tx[0], '+');
    CHECK_EQ(tx[1], 150); /* still at 1500 until the first frame */
    CHECK_EQ(tx[2], 150);
    CHECK_EQ(tx[3], 0);   /* channel 2 is off */
    ticks(5);
    tx_len = 0;
    send("QP0QP1Q\r");
    CHECK(tx_len == 3 && tx[0] == 100 && tx[1] == 200 && tx[2] == '.');
    /* queries are answered after the line's move */
    tx_len = 0;
    send("#0P2000 T1000 Q\r");
    CHECK(tx_len == 1 && tx[0] == '+');
    tx_len = 0;
    send("ver\r");
    CHECK(tx_len == 12 && memcmp(tx, "ARMFW 1.1.0\r", 12) == 0);
    /* the 9th query overflows the line: discarded */
    tx_len = 0;
    send("Q Q Q Q Q Q Q Q Q\r");
    CHECK_EQ(tx_len, 0);
    send("Q Q Q Q Q Q Q Q\r");
    CHECK_EQ(tx_len, 8);
}

static void test_esc_lf_case_spaces(void)
{
    reset();
    send("#0P1000\x1b\r");
    CHECK_EQ(core_pulse_us(0), 0);
    send("#0P1000\x1b#0P1100\r");
    CHECK_EQ(core_pulse_us(0), 1100);
    send("# 0 p 1200 \t t 0\r\n");
    CHECK_EQ(core_pulse_us(0), 1200);
    send("#0P13\n00\r"); /* LF is ignored, even inside a number */
    CHECK_EQ(core_pulse_us(0), 1300);
    send("\r\r\n");
    CHECK(get_status());
    CHECK_EQ(st.ascii_errors, 0);
}

static void test_invalid_lines_discarded_whole(void)
{
    static const char *bad[] = {
        "#0P2000 #6P1000\r", "#0P\r", "#0 2000\r", "X\r", "#0P2000 QP6\r", "S100\r",
        "#0P2000 STOP\r", "#0P2000 STOP 9\r", "#0P2000 VE\r", "P2000\r", "#0P2000 T\r",
        "#0P2000 -5\r", "#0P20 00\r", "#0P2000 \x01\r", "#0P2000 \xff\r", "#P2000\r", "#0P2000 QQP\r",
        "#0P2000 #1 S500\r", "#0P2000 STOPX\r",
    };
    unsigned i, n = sizeof bad / sizeof bad[0];
    reset();
    send("#0P1500\r");
    for (i = 0; i < n; i++) {
        tx_len = 0;
        send(bad[i]);
        if (core_pulse_us(0) != 1500 || tx_len != 0)
            printf("  line %u was not discarded\n", i);
        CHECK_EQ(core_pulse_us(0), 1500);
        CHECK_EQ(tx_len, 0);
    }
    CHECK(get_status());
    CHECK_EQ(st.ascii_errors, n);
    /* the parser recovers at once */
    send("#0P1600\r");
    CHECK_EQ(core_pulse_us(0), 1600);
}

static void test_stop_channel_and_limp(void)
{
    reset();
    send("#0P1000 #1P1000\r");
    send("#0P2000 #1P2000 T1000\r");
    ticks(10);
    send("STOP 0\r");
    CHECK_EQ(core_pulse_us(0), 1200);
    ticks(10);
    CHECK_EQ(core_pulse_us(0), 1200);
    CHECK_EQ(core_pulse_us(1), 1400);
    send("stop1\r");
    tx_len = 0;
    send("Q\r");
    CHECK(tx_len == 1 && tx[0] == '.');
    send("#1P0\r");
    CHECK_EQ(core_pulse_us(1), 0);
    CHECK_EQ(core_pulse_us(0), 1200);
    /* limp then move again: starts from the remembered position */
    send("#1P1600T100\r");
    CHECK_EQ(core_pulse_us(1), 1400);
    ticks(5);
    CHECK_EQ(core_pulse_us(1), 1600);
    /* STOP and a group on one line: STOP first, then the group */
    send("#2P1000\r#2P2000T1000\r");
    ticks(5);
    send("STOP 2 #3P1800\r");
    ticks(5);
    CHECK_EQ(core_pulse_us(2), 1100);
    CHECK_EQ(core_pulse_us(3), 1800);
}

static void test_binary_stop_limp_heartbeat(void)
{
    reset();
    set_all(1, 1000, 0);
    set_all(2, 2000, 1000);
    ticks(25);
    tx_len = 0;
    send_frame(3, 0x02, NULL, 0);
    CHECK(is_ack(0, 3));
    ticks(10);
    CHECK_EQ(core_pulse_us(4), 1500);
    CHECK(get_status());
    CHECK_EQ(st.target[4], 1500);
    CHECK_EQ(st.flags & 1, 0);
    tx_len = 0;
    send_frame(4, 0x05, NULL, 0);
    CHECK(is_ack(0, 4));
    send_frame(5, 0x03, NULL, 0);
    CHECK(is_ack(6, 5));
    CHECK_EQ(core_pulse_us(0), 0);
    CHECK(get_status());
    CHECK_EQ(st.flags, 0x12);
    CHECK_EQ(st.frames_ok, 7); /* six frames, two STATUS_REQs (this one included) */
}

static void test_duplicates(void)
{
    reset();
    set_all(9, 1000, 0);
    send("#0P2000\r");
    tx_len = 0;
    set_all(9, 1000, 0); /* retry after a lost ACK: answered, not applied */
    CHECK(is_ack(0, 9));
    CHECK_EQ(core_pulse_us(0), 2000);
    set_all(10, 1100, 0);
    CHECK_EQ(core_pulse_us(0), 1100);
    /* STOP is always applied, even as a duplicate */
    send_frame(11, 0x02, NULL, 0);
    send("#0P2000T1000\r");
    ticks(5);
    send_frame(11, 0x02, NULL, 0);
    ticks(5);
    CHECK_EQ(core_pulse_us(0), 1190); /* held at 1100 + 900 * 5 / 50 */
    /* a NAKed frame does not become the reference */
    set_all(12, 1300, 0);
    send_frame(13, 0x7F, NULL, 0);
    send("#0P2000\r");
    set_all(12, 1300, 0);
    CHECK_EQ(core_pulse_us(0), 2000);
    set_all(13, 1400, 0);
    CHECK_EQ(core_pulse_us(0), 1400);
}

/* SET_TARGETS in SEQ order are applied; the reference shows in STATUS. */
static void test_seq_in_order(void)
{
    int ok = 1;
    unsigned i;
    reset();
    CHECK(get_status());
    CHECK_EQ(st.seq_ref, 0xFFFF); /* no reference at boot */
    for (i = 1; i <= 20; i++) {
        tx_len = 0;
        set_all((uint8_t)i, (uint16_t)(1000 + 10 * i), 0);
        if (!is_ack(0, (uint8_t)i) || core_pulse_us(0) != 1000 + 10 * i)
            ok = 0;
    }
    CHECK(ok);
    CHECK(status_at(21));
    CHECK_EQ(st.seq_ref, 20);
}

/* 128..255 ahead is an older frame arriving late: NAK STALE, not applied. */
static void test_seq_stale(void)
{
    reset();
    set_all(10, 1000, 0);
    tx_len = 0;
    set_all(138, 1100, 0); /* 128 ahead: just past the window */
    CHECK(is_nak(0, 138, 6));
    CHECK_EQ(core_pulse_us(0), 1000);
    tx_len = 0;
    set_all(137, 1200, 0); /* 127 ahead: the last newer one */
    CHECK(is_ack(0, 137));
    CHECK_EQ(core_pulse_us(0), 1200);
    /* a retry of an older frame written after a newer one */
    set_all(138, 1300, 0);
    tx_len = 0;
    set_all(137, 1200, 0); /* the duplicate of an older frame is old too */
    CHECK(is_nak(0, 137, 6));
    tx_len = 0;
    set_all(136, 1100, 0);
    CHECK(is_nak(0, 136, 6));
    CHECK_EQ(core_pulse_us(0), 1300);
    CHECK(status_at(139));
    CHECK_EQ(st.seq_ref, 138);
    CHECK_EQ(st.other_errors, 0); /* stale frames are well formed: counted in frames_ok */
    CHECK_EQ(st.frames_ok, 7);
}

/* The window is modulo 256: 250 -> 5 is 11 ahead; the host's 255 -> 1 (it skips 0) is 2. */
static void test_seq_wraparound(void)
{
    reset();
    set_all(250, 1000, 0);
    set_all(5, 1100, 0);
    CHECK_EQ(core_pulse_us(0), 1100);
    tx_len = 0;
    set_all(250, 1000, 0); /* now 245 ahead: older */
    CHECK(is_nak(0, 250, 6));
    CHECK_EQ(core_pulse_us(0), 1100);
    set_all(254, 1200, 0); /* 249 ahead: older too */
    CHECK_EQ(core_pulse_us(0), 1100);
    reset();
    set_all(254, 1200, 0);
    set_all(255, 1300, 0);
    set_all(1, 1400, 0);
    CHECK_EQ(core_pulse_us(0), 1400);
    tx_len = 0;
    set_all(255, 1300, 0);
    CHECK(is_nak(0, 255, 6));
    reset();
    set_all(255, 1300, 0);
    set_all(0, 1500, 0); /* SEQ 0 is a SEQ like any other to this rule */
    CHECK_EQ(core_pulse_us(0), 1500);
}

/* STOP and LIMP apply whatever their SEQ, and move the reference only forward. */
static void test_seq_stop_always(void)
{
    reset();
    set_all(30, 1000, 0);
    set_all(31, 2000, 1000);
    ticks(5);
    tx_len = 0;
    send_frame(20, 0x02, NULL, 0); /* older than the reference: still applied */
    CHECK(is_ack(0, 20));
    ticks(5);
    CHECK_EQ(core_pulse_us(0), 1100);
    set_all(31, 1500, 0); /* the reference is still 31: a duplicate */
    CHECK_EQ(core_pulse_us(0), 1100);
    set_all(32, 1500, 0);
    CHECK_EQ(core_pulse_us(0), 1500);
    send_frame(40, 0x03, NULL, 0); /* a newer LIMP moves the reference to 40 */
    CHECK_EQ(core_pulse_us(0), 0);
    tx_len = 0;
    set_all(35, 1600, 0);
    CHECK(is_nak(0, 35, 6));
    CHECK_EQ(core_pulse_us(0), 0);
    send_frame(33, 0x03, NULL, 0); /* an old LIMP is applied too */
    set_all(41, 1600, 0);
    CHECK_EQ(core_pulse_us(0), 1600);
    send_frame(34, 0x03, NULL, 0);
    CHECK_EQ(core_pulse_us(0), 0);
    CHECK(status_at(42));
    CHECK_EQ(st.seq_ref, 41);
}

/* Heartbeats and status requests carry the reference along: after any
 * number of them the next motion frame is newer, and a motion retry behind a
 * few of them is still applied. */
static void test_seq_carried_by_other_frames(void)
{
    unsigned i;
    reset();
    set_all(10, 1000, 0);
    for (i = 11; i < 11 + 300; i++)
        send_frame((uint8_t)i, 0x05, NULL, 0);
    tx_len = 0;
    set_all((uint8_t)(11 + 300), 1100, 0);
    CHECK(is_ack(0, (uint8_t)(11 + 300)));
    CHECK_EQ(core_pulse_us(0), 1100);
    /* SET_TARGETS 100 lost on the wire; two heartbeats; its retry still counts */
    set_all(99, 1200, 0);
    send_frame(101, 0x05, NULL, 0);
    send_frame(102, 0x04, NULL, 0);
    set_all(100, 1300, 0);
    CHECK_EQ(core_pulse_us(0), 1300);
    /* but not once the board has accepted frames more than 64 ahead of it */
    set_all(110, 1400, 0);
    for (i = 111; i <= 180; i++)
        send_frame((uint8_t)i, 0x05, NULL, 0);
    tx_len = 0;
    set_all(112, 1500, 0);
    CHECK(is_nak(0, 112, 6));
    set_all(181, 1500, 0);
    CHECK_EQ(core_pulse_us(0), 1500);
}

/* WATCHDOG_CFG (a new host session) and a watchdog trip forget the reference. */
static void test_seq_reset_on_watchdog_cfg_and_trip(void)
{
    uint8_t p[2];
    reset();
    set_all(200, 1000, 0);
    put16(p, 100);
    send_frame(1, 0x06, p, 2); /* a console restarted: its SEQ count restarts too */
    CHECK(status_at(2));
    CHECK_EQ(st.seq_ref, 0xFFFF);
    tx_len = 0;
    set_all(2, 1100, 0);
    CHECK(is_ack(0, 2));
    CHECK_EQ(core_pulse_us(0), 1100);
    set_all(3, 1200, 0);
    CHECK_EQ(core_pulse_us(0), 1200);
    ticks(10); /* trips after 100 ms */
    tx_len = 0;
    set_all(190, 1300, 0); /* 187 ahead: stale for the old reference, but it was forgotten */
    CHECK(is_ack(0, 190));
    CHECK_EQ(core_pulse_us(0), 1300);
    set_all(191, 1400, 0);
    CHECK_EQ(core_pulse_us(0), 1400);
    tx_len = 0;
    set_all(150, 1200, 0);
    CHECK(is_nak(0, 150, 6));
    /* the frame that ends a trip forgets the reference even when it is not motion */
    ticks(10);
    CHECK(status_at(192));
    CHECK_EQ(st.flags & 0x08, 0x08);
    CHECK_EQ(st.seq_ref, 0xFFFF);
    set_all(150, 1500, 0);
    CHECK_EQ(core_pulse_us(0), 1500);
}

static void test_slew_limits_a_jump(void)
{
    int k, ok = 1;
    uint16_t prev;
    reset();
    set_all(1, 1000, 0);
    tx_len = 0;
    slew_all(2, 20);
    CHECK(is_ack(0, 2));
    tx_len = 0;
    set_all(3, 2000, 0); /* a jump: 1000 us at 20 us per frame is 50 frames */
    CHECK(is_ack(0, 3));
    CHECK_EQ(core_pulse_us(0), 1000);
    prev = 1000;
    for (k = 1; k <= 50; k++) {
        ticks(1);
        if (core_pulse_us(0) != prev + 20 || core_pulse_us(5) != core_pulse_us(0))
            ok = 0;
        prev = core_pulse_us(0);
    }
    CHECK(ok);
    CHECK_EQ(core_pulse_us(0), 2000);
    CHECK(get_status());
    CHECK_EQ(st.flags & 1, 0);
    /* a move asked in 100 ms is stretched the same way */
    set_all(4, 1000, 100);
    ticks(49);
    CHECK_EQ(core_pulse_us(0), 1020);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1000);
    /* one slower than the limit is left alone: 500 us in 1 s is 10 us per frame */
    set_all(5, 1500, 1000);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1010);
    ticks(49);
    CHECK_EQ(core_pulse_us(0), 1500);
    /* SSC-32 moves obey it too */
    send("#1P2500\r");
    ticks(1);
    CHECK_EQ(core_pulse_us(1), 1520);
    ticks(49);
    CHECK_EQ(core_pulse_us(1), 2500);
    /* the payload has six values */
    tx_len = 0;
    send_frame(6, 0x07, NULL, 0);
    CHECK(is_nak(0, 6, 4));
}

static void test_slew_zero_is_unlimited(void)
{
    uint16_t v[6] = { 0, 10, 0, 0, 0, 0 };
    reset();
    set_all(1, 1000, 0);
    slew_all(2, 0);
    set_all(3, 2000, 0);
    CHECK_EQ(core_pulse_us(0), 2000); /* jumps */
    set_all(4, 1000, 0);
    slew_cfg(5, v);
    send("#0P1500\r");
    CHECK_EQ(core_pulse_us(0), 1500); /* ch0 alone: still no limit */
    send("#0P1000\r");
    /* in a group the slowest channel sets the pace: both arrive together */
    set_all(6, 1500, 0);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1010);
    CHECK_EQ(core_pulse_us(1), 1010);
    ticks(48);
    CHECK(core_pulse_us(0) < 1500 && core_pulse_us(1) < 1500);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1500);
    CHECK_EQ(core_pulse_us(1), 1500);
}

/* A backlog arriving all at once (a stalled link resuming) moves no servo
 * faster than its limit, and a limit set during a move applies at once. */
static void test_slew_backlog_and_retime(void)
{
    unsigned i;
    int k, ok = 1;
    uint16_t prev;
    reset();
    set_all(1, 1000, 0);
    slew_all(2, 20);
    for (i = 0; i < 50; i++) /* one second of 20 us steps, in one burst */
        set_all((uint8_t)(3 + i), (uint16_t)(1000 + 20 * (i + 1)), 20);
    prev = core_pulse_us(0);
    for (k = 0; k < 60; k++) {
        ticks(1);
        if (core_pulse_us(0) - prev > 20)
            ok = 0;
        prev = core_pulse_us(0);
    }
    CHECK(ok);
    CHECK_EQ(core_pulse_us(0), 2000);
    /* 1000 us in 5 frames, limited to 20 after the first frame */
    slew_all(60, 0);
    set_all(61, 1000, 100);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1800);
    slew_all(62, 20);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1780);
    ticks(39);
    CHECK_EQ(core_pulse_us(0), 1000);
    /* the limits live in RAM until the next SLEW_CFG or a reset */
    reset();
    set_all(1, 1000, 0);
    set_all(2, 2000, 0);
    CHECK_EQ(core_pulse_us(0), 2000);
}

static void test_naks(void)
{
    uint8_t f[64];
    unsigned n;
    uint8_t two[2] = { 0, 0 };
    reset();
    /* CRC */
    n = make_frame(f, 33, 0x05, NULL, 0);
    f[n - 1] ^= 1;
    feed(f, n);
    CHECK(is_nak(0, 33, 1));
    /* LENGTH: seq unknown -> 0 */
    tx_len = 0;
    f[0] = 0xA5;
    f[1] = 49;
    feed(f, 2);
    CHECK(is_nak(0, 0, 2));
    /* TYPE */
    tx_len = 0;
    send_frame(34, 0x80, NULL, 0);
    CHECK(is_nak(0, 34, 3));
    /* PAYLOAD */
    tx_len = 0;
    send_frame(35, 0x01, two, 2);
    CHECK(is_nak(0, 35, 4));
    tx_len = 0;
    send_frame(36, 0x05, two, 1);
    CHECK(is_nak(0, 36, 4));
    /* TIMEOUT after 3 idle ticks, not 2 */
    tx_len = 0;
    n = make_frame(f, 37, 0x05, NULL, 0);
    feed(f, 4);
    ticks(2);
    CHECK_EQ(tx_len, 0);
    ticks(1);
    CHECK(is_nak(0, 37, 5));
    tx_len = 0;
    feed(f, 2);
    ticks(3);
    CHECK(is_nak(0, 0, 5));
    /* parser is idle again: ASCII works */
    tx_len = 0;
    send("Q\r");
    CHECK(tx_len == 1 && tx[0] == '.');
    CHECK(get_status());
    CHECK_EQ(st.crc_errors, 1);
    CHECK_EQ(st.other_errors, 6); /* LENGTH, TYPE, 2 x PAYLOAD, 2 x TIMEOUT */
    CHECK_EQ(st.frames_ok, 1);    /* the STATUS_REQ itself */
}

static void test_rescan_after_bad_frames(void)
{
    uint8_t a[64], b[64], buf[160];
    unsigned na, nb;
    uint8_t p[14];
    int i;
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, 2000);
    put16(p + 12, 0);

    /* 1. a dropped byte in frame A: B's sync completes A, A fails, B is found */
    reset();
    na = make_frame(a, 1, 0x01, p, 14);
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, 1100);
    nb = make_frame(b, 2, 0x01, p, 14);
    memcpy(buf, a, 10);
    memcpy(buf + 10, a + 11, na - 11); /* byte 10 lost */
    memcpy(buf + na - 1, b, nb);
    feed(buf, na - 1 + nb);
    CHECK(is_nak(0, 1, 1));
    CHECK(is_ack(7, 2));
    CHECK_EQ(core_pulse_us(0), 1100);

    /* 2. A's LEN corrupted upward: A swallows B, fails its CRC, B is rescanned */
    reset();
    memcpy(buf, a, na);
    buf[1] = 40;
    memcpy(buf + na, b, nb);
    feed(buf, na + nb);
    /* A needs 46 bytes, has 20 + 20 = 40: wait for the timeout */
    CHECK_EQ(tx_len, 0);
    ticks(3);
    CHECK(is_nak(0, 1, 5));
    CHECK(is_ack(7, 2));
    CHECK_EQ(core_pulse_us(0), 1100);

    /* 3. A's LEN corrupted to 0xA5 (> 48): NAK LENGTH, and that byte is a sync
     *    itself; everything after is rescanned and B still gets through */
    reset();
    memcpy(buf, a, na);
    buf[1] = 0xA5;
    memcpy(buf + na, b, nb);
    feed(buf, na + nb);
    CHECK(is_nak(0, 0, 2));
    CHECK_EQ(core_pulse_us(0), 1100);
    CHECK(get_status());
    CHECK_EQ(st.frames_ok, 2); /* B, and the status request */

    /* 4. garbage with stray syncs before a good frame */
    reset();
    buf[0] = 0xA5; buf[1] = 0xA5; buf[2] = 0xA5; buf[3] = 3; buf[4] = 0xA5;
    memcpy(buf + 5, b, nb);
    feed(buf, 5 + nb);
    ticks(3);
    CHECK_EQ(core_pulse_us(0), 1100);
}

static void test_ascii_line_survives_binary_frame(void)
{
    reset();
    send("#0P1");
    send_frame(5, 0x05, NULL, 0);
    send("234\r");
    CHECK(is_ack(0, 5));
    CHECK_EQ(core_pulse_us(0), 1234);
}

static void test_watchdog(void)
{
    uint8_t p[2];
    reset();
    set_all(1, 1500, 0);
    ticks(1000);
    CHECK_EQ(core_pulse_us(0), 1500); /* disabled at boot */
    CHECK(get_status());
    CHECK_EQ(st.flags & 0x0C, 0);
    put16(p, 100); /* 100 ms: trips at the 6th tick without traffic */
    send_frame(2, 0x06, p, 2);
    set_all(3, 2500, 1000);
    ticks(5);
    CHECK_EQ(core_pulse_us(0), 1600);
    ticks(1); /* trip: holds before this frame's step */
    CHECK_EQ(core_pulse_us(0), 1600);
    ticks(10);
    CHECK_EQ(core_pulse_us(0), 1600);
    /* ASCII cannot move while tripped, but can still query */
    tx_len = 0;
    send("#0P2000\rQ\r");
    CHECK_EQ(core_pulse_us(0), 1600);
    CHECK(tx_len == 1 && tx[0] == '.');
    /* the STATUS_REQ that clears the trip still reports it, once */
    CHECK(get_status());
    CHECK_EQ(st.flags & 0x0C, 0x0C);
    CHECK_EQ(st.target[0], 1600);
    CHECK_EQ(st.wd_ms, 100);
    CHECK(get_status());
    CHECK_EQ(st.flags & 0x0C, 0x04);
    ticks(4); /* less than the timeout: not tripped again */
    CHECK_EQ(core_pulse_us(0), 1600); /* the old move did not resume */
    /* a heartbeat every 5 ticks keeps it alive */
    set_all(4, 2000, 400);
    {
        int i;
        for (i = 0; i < 4; i++) {
            ticks(5);
            send_frame((uint8_t)(10 + i), 0x05, NULL, 0);
        }
    }
    CHECK_EQ(core_pulse_us(0), 2000);
    /* disable */
    put16(p, 0);
    send_frame(20, 0x06, p, 2);
    ticks(1000);
    CHECK(get_status());
    CHECK_EQ(st.flags & 0x0C, 0);
}

/* xorshift: deterministic pseudo-random bytes for the soak test */
static uint32_t rng = 2463534242u;
static uint8_t next_byte(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return (uint8_t)rng;
}

static void test_random_soak_stays_in_limits(void)
{
    static const char alphabet[] = "#0123456789PSTQVERO \r\x1b\n";
    uint8_t f[64], payload[48];
    unsigned i, j;
    int ch, ok = 1;
    reset();
    for (i = 0; i < 200000u; i++) {
        uint8_t r = next_byte();
        if (r < 150)
            core_rx_byte((uint8_t)alphabet[next_byte() % (sizeof alphabet - 1)]);
        else if (r < 250)
            core_rx_byte(next_byte());
        else {
            uint8_t len = (uint8_t)(next_byte() % 16);
            for (j = 0; j < len; j++)
                payload[j] = next_byte();
            if (next_byte() & 1)
                len = 14;
            feed(f, make_frame(f, next_byte(), (uint8_t)(1 + next_byte() % 7), payload, len));
        }
        if ((i & 15) == 0)
            core_frame_tick();
        for (ch = 0; ch < 6; ch++) {
            uint16_t pw = core_pulse_us((uint8_t)ch);
            if (pw != 0 && (pw < limits_min((uint8_t)ch) || pw > limits_max((uint8_t)ch)))
                ok = 0;
        }
        tx_len = 0;
    }
    CHECK(ok);
}

int main(void)
{
    static const struct test_case tests[] = {
        { "crc_check_value", test_crc_check_value },
        { "boot_outputs_off_at_park", test_boot_outputs_off_at_park },
        { "ascii_jump_and_clamp", test_ascii_jump_and_clamp },
        { "binary_clamp_and_limp", test_binary_clamp_and_limp },
        { "group_slowest_wins", test_group_slowest_wins },
        { "linear_interpolation_exact", test_linear_interpolation_exact },
        { "q_qp_ver", test_q_qp_ver },
        { "esc_lf_case_spaces", test_esc_lf_case_spaces },
        { "invalid_lines_discarded_whole", test_invalid_lines_discarded_whole },
        { "stop_channel_and_limp", test_stop_channel_and_limp },
        { "binary_stop_limp_heartbeat", test_binary_stop_limp_heartbeat },
        { "duplicates", test_duplicates },
        { "seq_in_order", test_seq_in_order },
        { "seq_stale", test_seq_stale },
        { "seq_wraparound", test_seq_wraparound },
        { "seq_stop_always", test_seq_stop_always },
        { "seq_carried_by_other_frames", test_seq_carried_by_other_frames },
        { "seq_reset_on_watchdog_cfg_and_trip", test_seq_reset_on_watchdog_cfg_and_trip },
        { "slew_limits_a_jump", test_slew_limits_a_jump },
        { "slew_zero_is_unlimited", test_slew_zero_is_unlimited },
        { "slew_backlog_and_retime", test_slew_backlog_and_retime },
        { "naks", test_naks },
        { "rescan_after_bad_frames", test_rescan_after_bad_frames },
        { "ascii_line_survives_binary_frame", test_ascii_line_survives_binary_frame },
        { "watchdog", test_watchdog },
        { "random_soak_stays_in_limits", test_random_soak_stays_in_limits },
    };
    return run_tests(tests, (int)(sizeof tests / sizeof tests[0]));
}
