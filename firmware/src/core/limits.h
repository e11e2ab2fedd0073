/*
 * limits.h - per-channel pulse limits, park positions and slew limits.
 * Every pulse the core ever outputs has passed through limits_clamp(), and
 * every move is timed so that no channel changes by more than its slew limit
 * in one frame (see motion.c).
 */
#ifndef CORE_LIMITS_H
#define CORE_LIMITS_H

#include <stdint.h>

void limits_init(void); /* slew limits back to their boot value: 0, no limit */
uint16_t limits_min(uint8_t ch);
uint16_t limits_max(uint8_t ch);
uint16_t limits_park(uint8_t ch);
/* p clamped into [min, max] of channel ch (p = 0 is NOT special here). */
uint16_t limits_clamp(uint8_t ch, uint16_t p);
/* Largest change of ch's pulse in one 20 ms frame, us; 0 = no limit. */
uint16_t limits_slew(uint8_t ch);
void limits_set_slew(uint8_t ch, uint16_t us_per_frame);

#endif
