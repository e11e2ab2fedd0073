/*
 * test_core.c - host unit tests of the portable firmware core: both parsers,
 * timing, the watchdog, NAKs and rescans, a random soak. The sequence rule and
 * the slew limit (issue 11) are in test_defences.c; the harness (bytes in,
 * replies out, frames with an independent CRC) in harness.c.
 */
#include <stdint.h>
#include <string.h>

#define TEST_UTIL_MAIN
#include "../src/core/core.h"
#include "../src/core/crc16.h"
#include "../src/core/limits.h"
#include "../src/core/config.h"
#include "harness.h"

#define VER_LINE ("ARMFW 1.2.0+" FW_REVISION "\r")
#include "test_util.h"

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
    CHECK(st.ver[0] == FW_VERSION_MAJOR && st.ver[1] == FW_VERSION_MINOR && st.ver[2] == FW_VERSION_PATCH);
    CHECK(st.ver[0] == 1 && st.ver[1] == 2 && st.ver[2] == 0);
    CHECK(st.revision == (uint32_t)FW_REVISION_NUM);
    /* the first command starts the output from park: a ramp begins at 1500 */
    send_text("#3P1700T100\r");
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
    send_text("#0P1200\r");
    CHECK_EQ(core_pulse_us(0), 1200);
    send_text("#0P3000\r#1P100\r#2P99999\r#3P500\r#4P2500\r#5P1\r");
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
    send_text("#0P1500 #1P1500\r");
    /* ch1: 1000 us at 500 us/s = 2 s = 100 frames, beats T1000 and ch0 */
    send_text("#0P1000 #1P2500S500 T1000\r");
    ticks(50);
    CHECK_EQ(core_pulse_us(0), 1250);
    CHECK_EQ(core_pulse_us(1), 2000);
    ticks(49);
    CHECK(core_pulse_us(0) > 1000 && core_pulse_us(1) < 2500);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1000);
    CHECK_EQ(core_pulse_us(1), 2500);
    /* T slower than S: T wins */
    send_text("#0P1100S1000 T2000\r"); /* S alone would take 100 ms */
    for (k = 0; k < 99; k++)
        core_frame_tick();
    CHECK(core_pulse_us(0) < 1100);
    ticks(1);
    CHECK_EQ(core_pulse_us(0), 1100);
    /* S alone (no T): rounded up to whole frames, 333 us at 1000 us/s = 333 ms = 17 frames */
    send_text("#2P1500\r#2P1833S1000\r");
    ticks(16);
    CHECK(core_pulse_us(2) < 1833);
    ticks(1);
    CHECK_EQ(core_pulse_us(2), 1833);
    /* S0 means no limit: jumps */
    send_text("#2P900S0\r");
    CHECK_EQ(core_pulse_us(2), 900);
}

static void test_linear_interpolation_exact(void)
{
    int k;
    int ok = 1;
    reset();
    send_text("#0P1500 #1P1500\r");
    send_text("#0P2499 #1P500 T140\r"); /* 7 frames: +999 and -1000 */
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
    send_text("Q\r");
    CHECK(tx_len == 1 && tx[0] == '.');
    send_text("#0P1000 #1P2000 T100\r");
    tx_len = 0;
    send_text("Q QP0 QP1 qp2\r");
    CHECK_EQ(tx_len, 4);
    CHECK_EQ(tx[0], '+');
    CHECK_EQ(tx[1], 150); /* still at 1500 until the first frame */
    CHECK_EQ(tx[2], 150);
    CHECK_EQ(tx[3], 0);   /* channel 2 is off */
    ticks(5);
    tx_len = 0;
    send_text("QP0QP1Q\r");
    CHECK(tx_len == 3 && tx[0] == 100 && tx[1] == 200 && tx[2] == '.');
    /* queries are answered after the line's move */
    tx_len = 0;
    send_text("#0P2000 T1000 Q\r");
    CHECK(tx_len == 1 && tx[0] == '+');
    tx_len = 0;
    send_text("ver\r");
    CHECK(tx_len == strlen(VER_LINE) && memcmp(tx, VER_LINE, tx_len) == 0);
    /* the 9th query overflows the line: discarded */
    tx_len = 0;
    send_text("Q Q Q Q Q Q Q Q Q\r");
    CHECK_EQ(tx_len, 0);
    send_text("Q Q Q Q Q Q Q Q\r");
    CHECK_EQ(tx_len, 8);
}

static void test_esc_lf_case_spaces(void)
{
    reset();
    send_text("#0P1000\x1b\r");
    CHECK_EQ(core_pulse_us(0), 0);
    send_text("#0P1000\x1b#0P1100\r");
    CHECK_EQ(core_pulse_us(0), 1100);
    send_text("# 0 p 1200 \t t 0\r\n");
    CHECK_EQ(core_pulse_us(0), 1200);
    send_text("#0P13\n00\r"); /* LF is ignored, even inside a number */
    CHECK_EQ(core_pulse_us(0), 1300);
    send_text("\r\r\n");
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
    send_text("#0P1500\r");
    for (i = 0; i < n; i++) {
        tx_len = 0;
        send_text(bad[i]);
        if (core_pulse_us(0) != 1500 || tx_len != 0)
            printf("  line %u was not discarded\n", i);
        CHECK_EQ(core_pulse_us(0), 1500);
        CHECK_EQ(tx_len, 0);
    }
    CHECK(get_status());
    CHECK_EQ(st.ascii_errors, n);
    /* the parser recovers at once */
    send_text("#0P1600\r");
    CHECK_EQ(core_pulse_us(0), 1600);
}

static void test_stop_channel_and_limp(void)
{
    reset();
    send_text("#0P1000 #1P1000\r");
    send_text("#0P2000 #1P2000 T1000\r");
    ticks(10);
    send_text("STOP 0\r");
    CHECK_EQ(core_pulse_us(0), 1200);
    ticks(10);
    CHECK_EQ(core_pulse_us(0), 1200);
    CHECK_EQ(core_pulse_us(1), 1400);
    send_text("stop1\r");
    tx_len = 0;
    send_text("Q\r");
    CHECK(tx_len == 1 && tx[0] == '.');
    send_text("#1P0\r");
    CHECK_EQ(core_pulse_us(1), 0);
    CHECK_EQ(core_pulse_us(0), 1200);
    /* limp then move again: starts from the remembered position */
    send_text("#1P1600T100\r");
    CHECK_EQ(core_pulse_us(1), 1400);
    ticks(5);
    CHECK_EQ(core_pulse_us(1), 1600);
    /* STOP and a group on one line: STOP first, then the group */
    send_text("#2P1000\r#2P2000T1000\r");
    ticks(5);
    send_text("STOP 2 #3P1800\r");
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
    send_text("#0P2000\r");
    tx_len = 0;
    set_all(9, 1000, 0); /* retry after a lost ACK: answered, not applied */
    CHECK(is_ack(0, 9));
    CHECK_EQ(core_pulse_us(0), 2000);
    set_all(10, 1100, 0);
    CHECK_EQ(core_pulse_us(0), 1100);
    /* STOP is always applied, even as a duplicate */
    send_frame(11, 0x02, NULL, 0);
    send_text("#0P2000T1000\r");
    ticks(5);
    send_frame(11, 0x02, NULL, 0);
    ticks(5);
    CHECK_EQ(core_pulse_us(0), 1190); /* held at 1100 + 900 * 5 / 50 */
    /* a NAKed frame does not become the reference */
    set_all(12, 1300, 0);
    send_frame(13, 0x7F, NULL, 0);
    send_text("#0P2000\r");
    set_all(12, 1300, 0);
    CHECK_EQ(core_pulse_us(0), 2000);
    set_all(13, 1400, 0);
    CHECK_EQ(core_pulse_us(0), 1400);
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
    send_text("Q\r");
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
    send_text("#0P1");
    send_frame(5, 0x05, NULL, 0);
    send_text("234\r");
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
    send_text("#0P2000\rQ\r");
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

/* test_defences.c */
extern const struct test_case defence_tests[];
extern const int defence_test_count;
/* test_limits.c */
extern const struct test_case limits_tests[];
extern const int limits_test_count;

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
        { "naks", test_naks },
        { "rescan_after_bad_frames", test_rescan_after_bad_frames },
        { "ascii_line_survives_binary_frame", test_ascii_line_survives_binary_frame },
        { "watchdog", test_watchdog },
        { "random_soak_stays_in_limits", test_random_soak_stays_in_limits },
    };
    const struct test_case *const lists[3] = { tests, defence_tests, limits_tests };
    const int counts[3] = { (int)(sizeof tests / sizeof tests[0]), defence_test_count, limits_test_count };
    return run_tests(lists, counts, 3);
}
