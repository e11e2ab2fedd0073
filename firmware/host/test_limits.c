/*
 * test_limits.c - the board's pulse limits in the data EEPROM (issue 14):
 * LIMITS_REQ / LIMITS_SET, the record surviving a power cycle, a blank or
 * corrupt record falling back to the compiled table, and the rule that a
 * host may only narrow the compiled bounds. See PROTOCOL.md, "Pulse limits".
 */
#include <stdint.h>
#include <string.h>

#include "../src/core/core.h"
#include "harness.h"
#include "test_util.h"

#define LIMITS_REQ 0x08
#define LIMITS_SET 0x09
#define LIMITS 0x83

struct limits {
    uint8_t table, origin;
    uint16_t min[6], max[6];
};

static struct limits got;

/* Ask for a table; 1 when a well formed LIMITS reply came back (decoded into got). */
static int read_limits(uint8_t seq, uint8_t table)
{
    unsigned at = tx_len;
    const uint8_t *p;
    int ch;
    send_frame(seq, LIMITS_REQ, &table, 1);
    if (reply_at(at, seq, LIMITS) != 26)
        return 0;
    p = tx + at + 4;
    got.table = p[0];
    got.origin = p[1];
    for (ch = 0; ch < 6; ch++) {
        got.min[ch] = get16(p + 2 + 4 * ch);
        got.max[ch] = get16(p + 4 + 4 * ch);
    }
    tx_len = at;
    return 1;
}

static void write_limits(uint8_t seq, const uint16_t mn[6], const uint16_t mx[6])
{
    uint8_t p[24];
    int ch;
    for (ch = 0; ch < 6; ch++) {
        put16(p + 4 * ch, mn[ch]);
        put16(p + 4 * ch + 2, mx[ch]);
    }
    send_frame(seq, LIMITS_SET, p, 24);
}

static const uint16_t narrow_min[6] = { 900, 800, 700, 1000, 600, 1100 };
static const uint16_t narrow_max[6] = { 2100, 2200, 2300, 2000, 2400, 1900 };

static int limits_are(const uint16_t mn[6], const uint16_t mx[6])
{
    return memcmp(got.min, mn, sizeof got.min) == 0 && memcmp(got.max, mx, sizeof got.max) == 0;
}

static int compiled_in_force(void)
{
    static const uint16_t mn[6] = { 500, 500, 500, 500, 500, 500 };
    static const uint16_t mx[6] = { 2500, 2500, 2500, 2500, 2500, 2500 };
    return read_limits(0x30, 0) && got.origin == 0 && limits_are(mn, mx);
}

/* A blank EEPROM (0xFF, as shipped) gives the compiled table; both tables read back. */
static void test_limits_blank_is_compiled(void)
{
    reset();
    CHECK(compiled_in_force());
    CHECK_EQ(got.table, 0);
    CHECK(read_limits(0x31, 1));
    CHECK_EQ(got.table, 1);
    CHECK_EQ(got.origin, 0);
    CHECK_EQ(got.min[0], 500);
    CHECK_EQ(got.max[5], 2500);
    /* no such table: a payload error, counted like one */
    tx_len = 0;
    send_frame(0x32, LIMITS_REQ, (const uint8_t *)"\x02", 1);
    CHECK(is_nak(0, 0x32, 4));
    CHECK(get_status());
    CHECK_EQ(st.other_errors, 1);
}

/* Narrower limits are ACKed, stored, in force at once and after a power cycle. */
static void test_limits_narrow_stored_and_reloaded(void)
{
    reset();
    tx_len = 0;
    write_limits(1, narrow_min, narrow_max);
    CHECK(is_ack(0, 1));
    tx_len = 0;
    CHECK(read_limits(2, 0));
    CHECK(limits_are(narrow_min, narrow_max));
    CHECK_EQ(got.origin, 1);
    CHECK_EQ(eeprom[0], 1); /* layout version */
    CHECK_EQ(eeprom[1], 6);
    CHECK_EQ(get16(eeprom + 2), 900);
    CHECK_EQ(get16(eeprom + 26), ref_crc(eeprom, 26));
    power_cycle();
    CHECK(read_limits(3, 0));
    CHECK(limits_are(narrow_min, narrow_max));
    CHECK_EQ(got.origin, 1);
    /* the compiled bounds are still what they were */
    CHECK(read_limits(4, 1));
    CHECK_EQ(got.min[0], 500);
    /* storing the same record again writes no EEPROM byte */
    eeprom_writes = 0;
    tx_len = 0;
    write_limits(5, narrow_min, narrow_max);
    CHECK(is_ack(0, 5));
    CHECK_EQ(eeprom_writes, 0);
}

/* Setpoints are clamped to the limits in force, in both protocols, after a reboot too. */
static void test_limits_clamp_uses_new_limits(void)
{
    reset();
    write_limits(1, narrow_min, narrow_max);
    power_cycle();
    set_all(2, 500, 0);
    CHECK_EQ(core_pulse_us(0), 900);
    CHECK_EQ(core_pulse_us(3), 1000);
    set_all(3, 2500, 0);
    CHECK_EQ(core_pulse_us(2), 2300);
    CHECK_EQ(core_pulse_us(5), 1900);
    send_text("#1P600 #4P2450\r");
    CHECK_EQ(core_pulse_us(1), 800);
    CHECK_EQ(core_pulse_us(4), 2400);
}

/* Wider than the compiled bounds, or min >= max: NAK LIMITS, nothing changes. */
static void test_limits_widen_refused(void)
{
    uint16_t mn[6], mx[6];
    reset();
    write_limits(1, narrow_min, narrow_max);
    memcpy(mn, narrow_min, sizeof mn);
    memcpy(mx, narrow_max, sizeof mx);
    mn[2] = 499;
    eeprom_writes = 0;
    tx_len = 0;
    write_limits(2, mn, mx);
    CHECK(is_nak(0, 2, 7));
    mn[2] = 700;
    mx[4] = 2501;
    tx_len = 0;
    write_limits(3, mn, mx);
    CHECK(is_nak(0, 3, 7));
    mx[4] = 2400;
    mn[0] = mx[0] = 1500; /* an empty window */
    tx_len = 0;
    write_limits(4, mn, mx);
    CHECK(is_nak(0, 4, 7));
    CHECK_EQ(eeprom_writes, 0);
    tx_len = 0;
    CHECK(read_limits(5, 0));
    CHECK(limits_are(narrow_min, narrow_max));
    /* back to the full compiled bounds is narrowing too (equal is allowed) */
    tx_len = 0;
    CHECK(read_limits(6, 1));
    write_limits(7, got.min, got.max);
    CHECK(is_ack(0, 7));
    CHECK(read_limits(8, 0));
    CHECK_EQ(got.origin, 1); /* stored, though equal to the compiled table */
    CHECK(got.min[0] == 500 && got.max[0] == 2500 && got.min[5] == 500 && got.max[5] == 2500);
}

/* A corrupt or foreign record falls back to the compiled table at boot. */
static void test_limits_corrupt_falls_back(void)
{
    uint16_t crc;
    reset();
    write_limits(1, narrow_min, narrow_max);
    eeprom[7] ^= 0x10; /* one bit of channel 1's max */
    power_cycle();
    CHECK(compiled_in_force());
    set_all(2, 2500, 0);
    CHECK_EQ(core_pulse_us(1), 2500);
    /* a record with a good CRC but values outside the bounds (another build's table) */
    reset();
    write_limits(1, narrow_min, narrow_max);
    put16(eeprom + 2, 400);
    crc = ref_crc(eeprom, 26);
    put16(eeprom + 26, crc);
    power_cycle();
    CHECK(compiled_in_force());
    /* another layout version */
    reset();
    write_limits(1, narrow_min, narrow_max);
    eeprom[0] = 2;
    put16(eeprom + 26, ref_crc(eeprom, 26));
    power_cycle();
    CHECK(compiled_in_force());
}

/* The board never jumps a servo to obey new limits: an output that is on must lie within them. */
static void test_limits_refused_where_a_servo_is(void)
{
    uint16_t mn[6], mx[6];
    reset();
    memcpy(mn, narrow_min, sizeof mn);
    memcpy(mx, narrow_max, sizeof mx);
    send_text("#2P2400\r"); /* channel 2 on, above narrow_max[2] = 2300 */
    tx_len = 0;
    write_limits(1, mn, mx);
    CHECK(is_nak(0, 1, 8));
    CHECK(compiled_in_force());
    /* a target outside counts too, while the servo is still inside */
    send_text("#2P1500\r");
    send_text("#2P2400T1000\r");
    ticks(2);
    tx_len = 0;
    write_limits(2, mn, mx);
    CHECK(is_nak(0, 2, 8));
    /* limp channels may be anywhere: their remembered position is clamped */
    send_text("#2P2400\r");
    send_text("#2P0\r");
    tx_len = 0;
    write_limits(3, mn, mx);
    CHECK(is_ack(0, 3));
    send_text("#2P2000T1000\r");
    ticks(1);
    CHECK(core_pulse_us(2) <= 2300); /* the move starts from 2300, not from where it went limp */
    CHECK(core_pulse_us(2) > 2000);
}

/* Park (1500) outside the stored limits: a channel starts from the nearest limit after boot. */
static void test_limits_park_follows(void)
{
    uint16_t mn[6], mx[6];
    reset();
    memcpy(mn, narrow_min, sizeof mn);
    memcpy(mx, narrow_max, sizeof mx);
    mn[3] = 1600;
    tx_len = 0;
    write_limits(1, mn, mx);
    CHECK(is_ack(0, 1));
    power_cycle();
    send_text("#3P1800T100\r");
    CHECK_EQ(core_pulse_us(3), 1600); /* its first pulse is where it starts from */
    ticks(5);
    CHECK_EQ(core_pulse_us(3), 1800);
    CHECK(get_status());
    CHECK_EQ(st.target[5], 0); /* the others stay off */
}

/* An EEPROM that does not keep what was written: NAK EEPROM, the old limits stay in force. */
static void test_limits_eeprom_failure(void)
{
    reset();
    eeprom_stuck = 1;
    tx_len = 0;
    write_limits(1, narrow_min, narrow_max);
    eeprom_stuck = 0;
    CHECK(is_nak(0, 1, 9));
    CHECK(compiled_in_force());
}

const struct test_case limits_tests[] = {
    { "limits_blank_is_compiled", test_limits_blank_is_compiled },
    { "limits_narrow_stored_and_reloaded", test_limits_narrow_stored_and_reloaded },
    { "limits_clamp_uses_new_limits", test_limits_clamp_uses_new_limits },
    { "limits_widen_refused", test_limits_widen_refused },
    { "limits_corrupt_falls_back", test_limits_corrupt_falls_back },
    { "limits_refused_where_a_servo_is", test_limits_refused_where_a_servo_is },
    { "limits_park_follows", test_limits_park_follows },
    { "limits_eeprom_failure", test_limits_eeprom_failure },
};
const int limits_test_count = (int)(sizeof limits_tests / sizeof limits_tests[0]);
