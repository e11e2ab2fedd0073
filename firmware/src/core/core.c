/*
 * core.c - glue: routes bytes to the two parsers and runs the frame tick.
 *
 * Routing: 0xA5 never occurs in the 7-bit SSC-32 text, so a 0xA5 starts a
 * binary frame and every byte until that frame ends (or fails) belongs to it;
 * all other bytes go to the SSC-32 parser. An SSC-32 line being typed is not
 * disturbed by a binary frame arriving in the middle of it.
 */
#include "core.h"
#include "motion.h"
#include "limits.h"
#include "frame.h"
#include "binary.h"
#include "ssc32.h"
#include "watchdog.h"
#include "stats.h"

void core_init(void)
{
    stats_init();
    limits_init();
    motion_init();
    watchdog_init();
    frame_init();
    binary_init();
    ssc32_init();
}

void core_rx_byte(uint8_t b)
{
    if (frame_busy() || b == FRAME_SYNC)
        frame_rx(b);
    else
        ssc32_rx(b);
}

void core_frame_tick(void)
{
    stats.frame_count++;
    frame_tick();
    watchdog_tick(); /* a trip holds before this frame's step is taken */
    motion_tick();
}

uint16_t core_pulse_us(uint8_t ch)
{
    if (ch >= CORE_NUM_CHANNELS)
        return 0;
    return motion_output(ch);
}
