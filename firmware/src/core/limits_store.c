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

/* Byte i (0..LSTORE_SIZE-1) of the record for mn/mx. */
static uint8_t record_byte(const uint16_t *mn, const uint16_t *mx, uint8_t i, uint16_t crc)
{
    uint8_t ch, k;
    uint16_t v;
    if (i == 0u)
        return LSTORE_LAYOUT;
    if (i == 1u)
        return CORE_NUM_CHANNELS;
    if (i >= LSTORE_BODY)
        return (uint8_t)(i == LSTORE_BODY ? crc : crc >> 8);
    k = (uint8_t)(i - 2u);
    ch = (uint8_t)(k >> 2);
    v = (k & 2u) ? mx[ch] : mn[ch];
    return (uint8_t)((k & 1u) ? v >> 8 : v);
}

static uint16_t record_crc(const uint16_t *mn, const uint16_t *mx)
{
    uint8_t i;
    uint16_t crc = CRC16_INIT;
    for (i = 0; i < LSTORE_BODY; i++)
        crc = crc16_update(crc, record_byte(mn, mx, i, 0));
    return crc;
}

uint8_t lstore_load(uint16_t *mn, uint16_t *mx)
{
    uint8_t i, b, ch;
    uint16_t crc = CRC16_INIT;
    for (i = 0; i < LSTORE_BODY; i++)
        crc = crc16_update(crc, hal_eeprom_read((uint8_t)(LSTORE_ADDR + i)));
    if (hal_eeprom_read(LSTORE_ADDR) != LSTORE_LAYOUT || hal_eeprom_read(LSTORE_ADDR + 1u) != CORE_NUM_CHANNELS)
        return 0;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        b = (uint8_t)(LSTORE_ADDR + 2u + 4u * ch);
        mn[ch] = (uint16_t)(hal_eeprom_read(b) | ((uint16_t)hal_eeprom_read((uint8_t)(b + 1u)) << 8));
        mx[ch] = (uint16_t)(hal_eeprom_read((uint8_t)(b + 2u)) |
                            ((uint16_t)hal_eeprom_read((uint8_t)(b + 3u)) << 8));
    }
    return (uint8_t)(hal_eeprom_read(LSTORE_ADDR + LSTORE_BODY) == (uint8_t)crc &&
                     hal_eeprom_read(LSTORE_ADDR + LSTORE_BODY + 1u) == (uint8_t)(crc >> 8));
}

uint8_t lstore_save(const uint16_t *mn, const uint16_t *mx)
{
    uint8_t i, want;
    uint16_t crc = record_crc(mn, mx);
    for (i = 0; i < LSTORE_SIZE; i++) {
        want = record_byte(mn, mx, i, crc);
        if (hal_eeprom_read((uint8_t)(LSTORE_ADDR + i)) != want)
            hal_eeprom_write((uint8_t)(LSTORE_ADDR + i), want);
    }
    for (i = 0; i < LSTORE_SIZE; i++)
        if (hal_eeprom_read((uint8_t)(LSTORE_ADDR + i)) != record_byte(mn, mx, i, crc))
            return 0;
    return 1;
}
