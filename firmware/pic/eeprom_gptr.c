/*
 * Generic-pointer EEPROM helpers.  SDCC's libsdcc __gptrget/put jump to
 * ___eeprom_gptr{get,put}N when a generic pointer has the EEPROM tag; these
 * normally live in the non-free per-device library (absent from Debian).
 * The 18F452 has 256 bytes of EEPROM, so forward to libsdcc's 8-bit-address
 * implementations.  Only linked in if some code uses generic pointers.
 */
extern int __eeprom8_gptrget1;
extern int __eeprom8_gptrget2;
extern int __eeprom8_gptrget3;
extern int __eeprom8_gptrget4;
extern int __eeprom8_gptrput1;
extern int __eeprom8_gptrput2;
extern int __eeprom8_gptrput3;
extern int __eeprom8_gptrput4;

void __eeprom_gptrget1(void) __naked { __asm goto ___eeprom8_gptrget1 __endasm; }
void __eeprom_gptrget2(void) __naked { __asm goto ___eeprom8_gptrget2 __endasm; }
void __eeprom_gptrget3(void) __naked { __asm goto ___eeprom8_gptrget3 __endasm; }
void __eeprom_gptrget4(void) __naked { __asm goto ___eeprom8_gptrget4 __endasm; }
void __eeprom_gptrput1(void) __naked { __asm goto ___eeprom8_gptrput1 __endasm; }
void __eeprom_gptrput2(void) __naked { __asm goto ___eeprom8_gptrput2 __endasm; }
void __eeprom_gptrput3(void) __naked { __asm goto ___eeprom8_gptrput3 __endasm; }
void __eeprom_gptrput4(void) __naked { __asm goto ___eeprom8_gptrput4 __endasm; }
