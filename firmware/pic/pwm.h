/* PIC18F452 software servo PWM on RB0..RB5 (see pwm_isr.asm, README.md). */
#ifndef PIC_PWM_H
#define PIC_PWM_H
#include <stdint.h>

#define PWM_CHANNELS   6
#define PWM_FRAME_TICKS 200000UL        /* 20 ms at 10 MHz instruction clock */

extern volatile uint8_t pwm_frame;     /* set by the ISR at each frame start */

void pwm_init(void);                   /* all outputs low, frame timer running */
/* Publish the pulse widths (us; 0 = output off) for the next frame.  Call once
 * per frame, after pwm_frame was seen set (the ISR swaps tables at frame end). */
void pwm_schedule(const uint16_t *us);

#endif
