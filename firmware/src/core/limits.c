/*
 * limits.c - the servo limits tables.
 *
 * The firmware, not the PC, is the last line of defence: whatever arrives on
 * the wire, a pulse outside the limits in force is never generated, and no
 * channel moves faster than its slew limit.
 * Channel order: base, shoulder, elbow, wrist pitch, wrist rotate, gripper.
 *
 * abs_min/abs_max are the compiled absolute bounds, in flash: edit them to
 * match a measured arm (the console has its own, usually tighter, limits).
 * The limits in force (RAM) are those bounds, or a narrower table the host
 * stored in the data EEPROM with LIMITS_SET (limits_store.c): the host may
 * narrow the bounds, never widen them, so a bad EEPROM or a bad host can at
 * worst give back the compiled table.
 *
 * The slew limits are in RAM: the host sends them (SLEW_CFG) at every
 * connect, computed from the same per-joint speed limits its planner uses.
 * They are 0 (no limit) at boot: the firmware cannot know which servos and
 * which speeds the user's arm has, a compiled-in guess would be wrong for some
 * arm either way, and 0 keeps the stock SSC-32 behaviour (a line without T or
 * S jumps) for hosts that never send SLEW_CFG. A host that streams motion
 * sends SLEW_CFG before it moves.
 */
#include "limits.h"
#include "limits_store.h"
#include "core.h"

static const uint16_t abs_min[CORE_NUM_CHANNELS] = { 500, 500, 500, 500, 500, 500 };
static const uint16_t abs_max[CORE_NUM_CHANNELS] = { 2500, 2500, 2500, 2500, 2500, 2500 };
static const uint16_t park_us[CORE_NUM_CHANNELS] = { 1500, 1500, 1500, 1500, 1500, 1500 };
static uint16_t min_us[CORE_NUM_CHANNELS];
static uint16_t max_us[CORE_NUM_CHANNELS];
static uint16_t slew_us[CORE_NUM_CHANNELS];
static uint8_t origin;

/* The staged limits (lstore_min/max) in force. */
static void use_staged(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        min_us[ch] = lstore_min[ch];
        max_us[ch] = lstore_max[ch];
    }
    origin = LIMITS_FROM_EEPROM;
}

void limits_init(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        slew_us[ch] = 0;
        min_us[ch] = abs_min[ch];
        max_us[ch] = abs_max[ch];
    }
    origin = LIMITS_FROM_COMPILED;
    if (lstore_load() && limits_staged_valid())
        use_staged();
}

uint16_t limits_min(uint8_t ch) { return min_us[ch]; }
uint16_t limits_max(uint8_t ch) { return max_us[ch]; }
uint16_t limits_abs_min(uint8_t ch) { return abs_min[ch]; }
uint16_t limits_abs_max(uint8_t ch) { return abs_max[ch]; }
uint8_t limits_origin(void) { return origin; }
uint16_t limits_park(uint8_t ch) { return limits_clamp(ch, park_us[ch]); }
uint16_t limits_slew(uint8_t ch) { return slew_us[ch]; }
void limits_set_slew(uint8_t ch, uint16_t us_per_frame) { slew_us[ch] = us_per_frame; }

uint16_t limits_clamp(uint8_t ch, uint16_t p)
{
    if (p < min_us[ch])
        return min_us[ch];
    if (p > max_us[ch])
        return max_us[ch];
    return p;
}

uint8_t limits_staged_valid(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if (lstore_min[ch] < abs_min[ch] || lstore_max[ch] > abs_max[ch] || lstore_min[ch] >= lstore_max[ch])
            return 0;
    return 1;
}

uint8_t limits_store(void)
{
    if (!lstore_save())
        return 0;
    use_staged();
    return 1;
}
