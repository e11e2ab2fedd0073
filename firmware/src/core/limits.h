/*
 * limits.h - per-channel pulse limits and park positions.
 * Every pulse the core ever outputs has passed through limits_clamp().
 */
#ifndef CORE_LIMITS_H
#define CORE_LIMITS_H

#include <stdint.h>

uint16_t limits_min(uint8_t ch);
uint16_t limits_max(uint8_t ch);
uint16_t limits_park(uint8_t ch);
/* p clamped into [min, max] of channel ch (p = 0 is NOT special here). */
uint16_t limits_clamp(uint8_t ch, uint16_t p);

#endif
