/*
 * watchdog.h - the link heartbeat watchdog (not the PIC's hardware WDT).
 * Disabled at boot, as a stock SSC-32 has none. When enabled and no valid
 * binary frame arrives for timeout_ms, every channel holds where it is.
 */
#ifndef CORE_WATCHDOG_H
#define CORE_WATCHDOG_H

#include <stdint.h>

void watchdog_init(void);
void watchdog_configure(uint16_t timeout_ms); /* 0 disables */
void watchdog_feed(void);                     /* a valid binary frame arrived */
void watchdog_tick(void);                     /* once per frame */
uint8_t watchdog_enabled(void);
uint8_t watchdog_tripped(void);          /* tripped now (blocks ASCII moves) */
/* 1 when tripped now or since the last call (STATUS bit3), then forgets the past trip. */
uint8_t watchdog_take_trip_report(void);
uint16_t watchdog_timeout_ms(void);

#endif
