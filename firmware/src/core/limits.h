/*
 * limits.h - per-channel pulse limits, park positions and slew limits.
 * Every pulse the core ever outputs has passed through limits_clamp(), and
 * every move is timed so that no channel changes by more than its slew limit
 * in one frame (see motion.c).
 *
 * Two tables: the compiled absolute bounds (flash, never change) and the
 * limits in force (RAM), loaded at boot from the EEPROM record when it is
 * valid and lies within the bounds, else a copy of the bounds.
 */
#ifndef CORE_LIMITS_H
#define CORE_LIMITS_H

#include <stdint.h>

/* Where the limits in force came from (the LIMITS reply's origin byte). */
#define LIMITS_FROM_COMPILED 0u
#define LIMITS_FROM_EEPROM 1u

/* Slew limits back to 0 (no limit); the limits in force loaded from the
 * EEPROM record, or the compiled bounds when it is blank or invalid. */
void limits_init(void);
uint16_t limits_min(uint8_t ch); /* in force */
uint16_t limits_max(uint8_t ch);
uint16_t limits_abs_min(uint8_t ch); /* compiled bounds */
uint16_t limits_abs_max(uint8_t ch);
uint8_t limits_origin(void); /* LIMITS_FROM_* */
/* The compiled park pulse, clamped into the limits in force. */
uint16_t limits_park(uint8_t ch);
/* p clamped into [min, max] of channel ch (p = 0 is NOT special here). */
uint16_t limits_clamp(uint8_t ch, uint16_t p);
/* New limits are staged in lstore_min/lstore_max (limits_store.h) first.
 * 1 when every staged channel's min < max lies within its compiled bounds. */
uint8_t limits_staged_valid(void);
/* Stores the staged limits in the EEPROM and puts them in force; 0 (the
 * limits in force unchanged) when the EEPROM did not read back what was
 * written. The caller has checked limits_staged_valid(). */
uint8_t limits_store(void);
/* Largest change of ch's pulse in one 20 ms frame, us; 0 = no limit. */
uint16_t limits_slew(uint8_t ch);
void limits_set_slew(uint8_t ch, uint16_t us_per_frame);

#endif
