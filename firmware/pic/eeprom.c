/*
 * eeprom.c - the 18F452's 256-byte data EEPROM for the core (src/core/eeprom.h).
 *
 * Read: EEADR, EEPGD = CFGS = 0 (data EEPROM, not flash or config), RD; the
 * byte is in EEDATA on the next instruction. Write (datasheet 39564C, 6.4):
 * WREN, then the unlock sequence 0x55, 0xAA to EECON2 and WR, with every
 * interrupt off so nothing comes between its five instructions; then wait
 * for WR to clear (about 4 ms per byte; the main loop is blocked that long,
 * the servo ISR is not: it runs from its old table, so outputs keep their
 * pulses). Interrupts are off for the 5 instructions of the unlock only: a
 * servo edge due then is late by at most 0.5 us, and only during a
 * LIMITS_SET. The sequence is inline assembly because the compiler must not
 * put anything (a bank switch) between its instructions.
 */
#include <stdint.h>
#include "pic18f452.h"
#include "eeprom.h"

uint8_t hal_eeprom_read(uint8_t addr)
{
    EEADR = addr;
    EECON1bits.EEPGD = 0;
    EECON1bits.CFGS = 0;
    EECON1bits.RD = 1;
    return EEDATA;
}

void hal_eeprom_write(uint8_t addr, uint8_t b)
{
    uint8_t gie;
    while (EECON1bits.WR)
        ;
    EEADR = addr;
    EEDATA = b;
    EECON1bits.EEPGD = 0;
    EECON1bits.CFGS = 0;
    EECON1bits.WREN = 1;
    gie = INTCONbits.GIEH;
    INTCONbits.GIEH = 0;      /* with IPEN set, GIEH off masks both priorities */
    __asm
        movlw   0x55
        movwf   _EECON2, 0
        movlw   0xAA
        movwf   _EECON2, 0
        bsf     _EECON1, 1, 0 ; WR
    __endasm;
    if (gie)
        INTCONbits.GIEH = 1;
    while (EECON1bits.WR)     /* the write takes about 4 ms; WR clears when it is done */
        ;
    EECON1bits.WREN = 0;
    PIR2bits.EEIF = 0;
}
