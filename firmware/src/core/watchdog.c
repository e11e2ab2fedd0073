/*
 * watchdog.c - counts frame ticks since the last valid binary frame.
 *
 * The limit is ceil(timeout / 20 ms) + 1 ticks, so it never trips before the
 * configured timeout and at most one frame (20 ms) after it. Tripping only
 * holds the channels (targets := current pulses): there is nothing left to
 * resume, so the next valid frame clears the flag without moving anything.
 * A trip is also latched for the STATUS reply: the STATUS_REQ that ends a
 * trip (it is a valid frame) must still be able to report it.
 */
#include "watchdog.h"
#include "motion.h"

static uint16_t timeout_ms;
static uint16_t limit_ticks;
static uint16_t ticks;
static uint8_t tripped;
static uint8_t reported; /* a trip not yet shown in a STATUS reply */

void watchdog_init(void)
{
    timeout_ms = 0;
    limit_ticks = 0;
    ticks = 0;
    tripped = 0;
    reported = 0;
}

void watchdog_configure(uint16_t ms)
{
    timeout_ms = ms;
    limit_ticks = ms ? (uint16_t)(motion_ms_to_frames(ms) + 1u) : 0;
    ticks = 0;
    tripped = 0;
}

void watchdog_feed(void)
{
    ticks = 0;
    tripped = 0;
}

void watchdog_tick(void)
{
    if (timeout_ms == 0 || tripped)
        return;
    ticks++;
    if (ticks >= limit_ticks) {
        tripped = 1;
        reported = 1;
        motion_hold_all();
    }
}

uint8_t watchdog_enabled(void) { return timeout_ms != 0; }
uint8_t watchdog_tripped(void) { return tripped; }

uint8_t watchdog_take_trip_report(void)
{
    uint8_t r = (uint8_t)(reported | tripped);
    reported = 0;
    return r;
}
uint16_t watchdog_timeout_ms(void) { return timeout_ms; }
