/*
 * ssc32.h - the SSC-32 compatible ASCII subset (see PROTOCOL.md).
 * Parsed incrementally, character by character, into one pending line record
 * (no line buffer); the line is executed or discarded whole at CR.
 */
#ifndef CORE_SSC32_H
#define CORE_SSC32_H

#include <stdint.h>

#define SSC_ESC 0x1Bu

void ssc32_init(void);
void ssc32_rx(uint8_t c);

#endif
