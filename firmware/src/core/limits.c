/*
 * limits.c - the servo limits table.
 *
 * The firmware, not the PC, is the last line of defence: whatever arrives on
 * the wire, a pulse outside these bounds is never generated. Edit the table
 * to match a measured arm (the console has its own, usually tighter, limits).
 * Channel order: base, shoulder, elbow, wrist pitch, wrist rotate, gripper.
 */
#include "limits.h"
#include "core.h"

static const uint16_t min_us[CORE_NUM_CHANNELS] = { 500, 500, 500, 500, 500, 500 };
static const uint16_t max_us[CORE_NUM_CHANNELS] = { 2500, 2500, 2500, 2500, 2500, 2500 };
static const uint16_t park_us[CORE_NUM_CHANNELS] = { 1500, 1500, 1500, 1500, 1500, 1500 };

uint16_t limits_min(uint8_t ch) { return min_us[ch]; }
uint16_t limits_max(uint8_t ch) { return max_us[ch]; }
uint16_t limits_park(uint8_t ch) { return park_us[ch]; }

uint16_t limits_clamp(uint8_t ch, uint16_t p)
{
    if (p < min_us[ch])
        return min_us[ch];
    if (p > max_us[ch])
        return max_us[ch];
    return p;
}
