/*
 * test_defences.c - the firmware's own defences against a misbehaving host
 * (issue 11): the sequence rule for motion frames and the per-channel slew
 * limit. See PROTOCOL.md, "Sequence rule" and "Slew limit".
 */
#include <stdint.h>

#include "../src/core/core.h"
#include "harness.h"
#include "test_util.h"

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
    send_text("#1P2500\r");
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
    send_text("#0P1500\r");
    CHECK_EQ(core_pulse_us(0), 1500); /* ch0 alone: still no limit */
    send_text("#0P1000\r");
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

const struct test_case defence_tests[] = {
    { "seq_in_order", test_seq_in_order },
    { "seq_stale", test_seq_stale },
    { "seq_wraparound", test_seq_wraparound },
    { "seq_stop_always", test_seq_stop_always },
    { "seq_carried_by_other_frames", test_seq_carried_by_other_frames },
    { "seq_reset_on_watchdog_cfg_and_trip", test_seq_reset_on_watchdog_cfg_and_trip },
    { "slew_limits_a_jump", test_slew_limits_a_jump },
    { "slew_zero_is_unlimited", test_slew_zero_is_unlimited },
    { "slew_backlog_and_retime", test_slew_backlog_and_retime },
};
const int defence_test_count = (int)(sizeof defence_tests / sizeof defence_tests[0]);
