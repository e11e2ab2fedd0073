/*
 * limits_store.h - the board's pulse limits record in the data EEPROM.
 *
 * Layout (firmware/PROTOCOL.md, "Pulse limits in EEPROM"), at address 0:
 *   0       layout version (LSTORE_LAYOUT; 0xFF = blank)
 *   1       channel count (6)
 *   2..25   6 x { u16 min, u16 max } little-endian, channel 0..5
 *   26..27  CRC-16/CCITT-FALSE of bytes 0..25, little-endian
 * The rest of the 256 bytes is unused (left as it is).
 */
#ifndef CORE_LIMITS_STORE_H
#define CORE_LIMITS_STORE_H

#include <stdint.h>

#define LSTORE_LAYOUT 1u
#define LSTORE_ADDR 0u
#define LSTORE_BODY 26u /* bytes covered by the CRC */
#define LSTORE_SIZE 28u

/* The record's limits, as loaded or about to be saved. Plain arrays rather
 * than pointer parameters: SDCC's generic pointers cost flash on every use. */
extern uint16_t lstore_min[];
extern uint16_t lstore_max[];

/* Reads the record into lstore_min/max; 1 when its layout, count and CRC are
 * right (the values are not judged here), 0 otherwise. */
uint8_t lstore_load(void);
/* Writes lstore_min/max as the record (only the bytes that differ) and
 * reads it back; 1 when what reads back is exactly this record. */
uint8_t lstore_save(void);

#endif
