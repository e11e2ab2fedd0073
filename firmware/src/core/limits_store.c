/*
 * limits_store.c - the pulse limits record in the data EEPROM (layout in
 * limits_store.h).
 *
 * Only bytes that differ are written: an EEPROM cell wears out after about
 * 100 000 writes (1 000 000 typical on the 18F452), and each write takes
 * about 4 ms on the PIC, so a record that did not change costs nothing.
 * Power lost in the middle of a save leaves a record whose CRC fails: the
 * next boot then falls back to the compiled table, never to a half record.
 */
#include "limits_store.h"
#include "eeprom.h"
#include "crc16.h"
#include "core.h"

uint16_t lstore_min[CORE_NUM_CHANNELS];
uint16_t lstore_max[CORE_NUM_CHANNELS];

/* Byte i (0..LSTORE_BODY-1) of the record for lstore_min/max. */
static uint8_t body_byte(uint8_t i)
{
    uint8_t k;
    uint16_t v;
    if (i == 0u)
        return LSTORE_LAYOUT;
    if (i == 1u)
        return CORE_NUM_CHANNELS;
    k = (uint8_t)(i - 2u);
    v = (k & 2u) ? lstore_max[k >> 2] : lstore_min[k >> 2];
    return (uint8_t)((k & 1u) ? v >> 8 : v);
}

static uint16_t read_u16(uint8_t addr)
{
    return (uint16_t)(hal_eeprom_read(addr) | ((uint16_t)hal_eeprom_read((uint8_t)(addr + 1u)) << 8));
}

uint8_t lstore_load(void)
{
    uint8_t i;
    uint16_t crc = CRC16_INIT;
    for (i = 0; i < LSTORE_BODY; i++)
        crc = crc16_update(crc, hal_eeprom_read((uint8_t)(LSTORE_ADDR + i)));
    for (i = 0; i < CORE_NUM_CHANNELS; i++) {
        lstore_min[i] = read_u16((uint8_t)(LSTORE_ADDR + 2u + 4u * i));
        lstore_max[i] = read_u16((uint8_t)(LSTORE_ADDR + 4u + 4u * i));
    }
    return (uint8_t)(hal_eeprom_read(LSTORE_ADDR) == LSTORE_LAYOUT &&
                     hal_eeprom_read(LSTORE_ADDR + 1u) == CORE_NUM_CHANNELS &&
                     read_u16(LSTORE_ADDR + LSTORE_BODY) == crc);
}

/* Write b at addr unless it is there already; 1 when it reads back. */
static uint8_t put(uint8_t addr, uint8_t b)
{
    if (hal_eeprom_read(addr) != b)
        hal_eeprom_write(addr, b);
    return (uint8_t)(hal_eeprom_read(addr) == b);
}

uint8_t lstore_save(void)
{
    uint8_t i, b, ok = 1;
    uint16_t crc = CRC16_INIT;
    for (i = 0; i < LSTORE_BODY; i++) {
        b = body_byte(i);
        crc = crc16_update(crc, b);
        ok &= put((uint8_t)(LSTORE_ADDR + i), b);
    }
    ok &= put(LSTORE_ADDR + LSTORE_BODY, (uint8_t)crc);
    ok &= put(LSTORE_ADDR + LSTORE_BODY + 1u, (uint8_t)(crc >> 8));
    return ok;
}
