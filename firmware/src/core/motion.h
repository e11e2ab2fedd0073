/*
 * motion.h - per-channel position, target and linear interpolation.
 *
 * A move is expressed in whole frames; each frame tick advances every moving
 * channel by delta/frames with an integer error accumulator (Bresenham), so
 * the per-frame cost is 16-bit adds only and the target is hit exactly.
 */
#ifndef CORE_MOTION_H
#define CORE_MOTION_H

#include <stdint.h>

void motion_init(void);
/* Start moving ch from its current pulse to target (already clamped) over
 * frames ticks (0 = jump now), or more when its slew limit needs more. Turns
 * the output on. */
void motion_start(uint8_t ch, uint16_t target, uint16_t frames);
/* frames, or the frames ch's slew limit needs from where it is to target
 * when that is more: a group takes the largest over its channels. */
uint16_t motion_slew_frames(uint8_t ch, uint16_t target, uint16_t frames);
/* Re-time the moves in progress after a slew limit changed: a move that is
 * now too fast for its channel continues from where it is, stretched. */
void motion_retime(void);
void motion_hold(uint8_t ch);      /* stop where it is now, output unchanged */
void motion_hold_all(void);
void motion_limp(uint8_t ch);      /* output off, motion cancelled */
/* The limits changed: every channel whose output is off remembers a
 * position within them (it starts from there when it is next commanded). */
void motion_clamp_resting(void);
void motion_tick(void);

uint16_t motion_position(uint8_t ch); /* current pulse, remembered even when off */
uint16_t motion_output(uint8_t ch);   /* current pulse, or 0 when the output is off */
uint16_t motion_target_out(uint8_t ch); /* target, or 0 when off */
uint8_t motion_moving(void);       /* 1 when any channel still has frames to go */
uint8_t motion_all_off(void);      /* 1 when every output is off */
uint8_t motion_started(void);      /* 1 once any output was ever turned on */
/* Frames needed for a move lasting ms milliseconds (rounded up). */
uint16_t motion_ms_to_frames(uint16_t ms);

#endif
