/*
 * limits.c - the servo limits table.
 *
 * The firmware, not the PC, is the last line of defence: whatever arrives on
 * the wire, a pulse outside these bounds is never generated, and no channel
 * moves faster than its slew limit. Edit the table to match a measured arm
 * (the console has its own, usually tighter, limits).
 * Channel order: base, shoulder, elbow, wrist pitch, wrist rotate, gripper.
 *
 * The pulse bounds are constants in flash. The slew limits are in RAM: the
 * host sends them (SLEW_CFG) at every connect, computed from the same
 * per-joint speed limits its planner uses. They are 0 (no limit) at boot:
 * the firmware cannot know which servos and which speeds the user's arm has,
 * a compiled-in guess would be wrong for some arm either way, and 0 keeps the
 * stock SSC-32 behaviour (a line without T or S jumps) for hosts that never
 * send SLEW_CFG. A host that streams motion sends SLEW_CFG before it moves.
 */
#include "limits.h"
#include "core.h"

static const uint16_t min_us[CORE_NUM_CHANNELS] = { 500, 500, 500, 500, 500, 500 };
static const uint16_t max_us[CORE_NUM_CHANNELS] = { 2500, 2500, 2500, 2500, 2500, 2500 };
static const uint16_t park_us[CORE_NUM_CHANNELS] = { 1500, 1500, 1500, 1500, 1500, 1500 };
static uint16_t slew_us[CORE_NUM_CHANNELS];

void limits_init(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        slew_us[ch] = 0;
}

uint16_t limits_min(uint8_t ch) { return min_us[ch]; }
uint16_t limits_max(uint8_t ch) { return max_us[ch]; }
uint16_t limits_park(uint8_t ch) { return park_us[ch]; }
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
