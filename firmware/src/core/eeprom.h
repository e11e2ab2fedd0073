/*
 * eeprom.h - the data EEPROM as the core sees it: 256 bytes, read and write
 * one byte at a time. Provided by the platform, like hal_tx_byte(): the PIC
 * layer drives EEADR/EEDATA/EECON1 (pic/eeprom.c), the host build a 256-byte
 * image (a file for armsim, RAM for the unit tests and the fuzzer).
 *
 * hal_eeprom_write() returns when the byte is written (on the PIC: WR has
 * cleared, about 4 ms). An erased byte reads 0xFF.
 */
#ifndef CORE_EEPROM_H
#define CORE_EEPROM_H

#include <stdint.h>

#define EEPROM_SIZE 256u

uint8_t hal_eeprom_read(uint8_t addr);
void hal_eeprom_write(uint8_t addr, uint8_t b);

#endif
