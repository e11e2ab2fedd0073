/*
 * crc16.c - bitwise CRC-16/CCITT-FALSE.
 * Bitwise rather than a 512-byte table: flash on the PIC is cheap but not
 * free, and a 54-byte frame costs well under 0.1 ms at 10 MIPS.
 * Check value: "123456789" -> 0x29B1.
 */
#include "crc16.h"

uint16_t crc16_update(uint16_t crc, uint8_t b)
{
    uint8_t i;
    crc = (uint16_t)(crc ^ ((uint16_t)b << 8));
    for (i = 0; i < 8; i++) {
        if (crc & 0x8000u)
            crc = (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u);
        else
            crc = (uint16_t)(crc << 1);
    }
    return crc;
}
