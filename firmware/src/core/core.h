/*
 * core.h - the portable firmware core: the only interface a platform sees.
 *
 * The same sources build for the PIC18F452 (SDCC pic16) and for the host
 * (gcc/clang: unit tests, fuzzer, the simulated arm). A platform feeds received
 * bytes in, calls the frame tick once per 20 ms servo frame, reads the six
 * pulse widths to output, and provides hal_tx_byte() for replies.
 * See firmware/PROTOCOL.md for the protocols and the timing rules.
 */
#ifndef CORE_H
#define CORE_H

#include <stdint.h>

#define CORE_NUM_CHANNELS 6
#define CORE_FRAME_US 20000

/* All channels at park (1500 us default), outputs off until the first valid
 * motion command. Also resets every parser, counter, the watchdog, the slew
 * limits (0: none) and the binary sequence reference (none). */
void core_init(void);

/* Feed one received byte (main loop context, never from an ISR). */
void core_rx_byte(uint8_t b);

/* Once per 20 ms frame at frame start: interpolation, watchdog, timeouts. */
void core_frame_tick(void);

/* Pulse to output this frame for channel 0..5 in microseconds; 0 = output off. */
uint16_t core_pulse_us(uint8_t ch);

/* Provided by the platform: queue one reply byte. */
void hal_tx_byte(uint8_t b);

#endif
