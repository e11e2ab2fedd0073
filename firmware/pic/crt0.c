/*
 * Startup for the PIC18F452 (SDCC pic16, linked with --no-crt).
 *
 * SDCC's stock crt0iz clears RAM from 0xEFF down to 0x000; the 18F452 has
 * only 0x000-0x5FF (1536 bytes), and gpsim halts on the first write to the
 * missing RAM (cycle 13).  This version clears exactly the real RAM, then
 * copies the initialised-data table (_cinit, filled in by gplink) and calls
 * main().  The cinit loop follows SDCC's crt0iz.c (GPL with the usual
 * runtime linking exception; based on Microchip's C18 startup).
 */
extern int stack_end;
extern int TBLPTRU;
extern int TBLPTRH;
extern int TBLPTRL;
extern int FSR0L;
extern int FSR0H;
extern int TABLAT;
extern int POSTINC0;
extern int POSTDEC0;

/* forces gplink to emit the _cinit section */
char __uflags = 0;

extern void main(void);

void _entry(void) __naked __interrupt 0;
void _startup(void) __naked;

void _entry(void) __naked __interrupt 0
{
    __asm
        goto    __startup
    __endasm;
}

extern __code struct {
    unsigned short num_init;
    struct {
        unsigned long from;
        unsigned long to;
        unsigned long size;
    } entries[1];
} cinit;

#define a 0
#define src_ptr     0x00
#define byte_count  0x03
#define entry_count 0x05
#define entry_ptr   0x07

void _startup(void) __naked
{
    __asm
        lfsr    1, _stack_end
        lfsr    2, _stack_end
        clrf    _TBLPTRU, a
        bsf     0xa6, 7, a          ; EECON1.EEPGD = 1: TBLPTR reads program memory
        bcf     0xa6, 6, a          ; EECON1.CFGS = 0

        ; clear RAM 0x5FF..0x000 (the 18F452 has 1536 bytes; 0x600-0xF7F absent)
        setf    _FSR0L, a
        movlw   0x05
        movwf   _FSR0H, a
        setf    0x00, a             ; sentinel at 0x000
clear_loop:
        clrf    _POSTDEC0, a
        movf    0x00, w, a
        bnz     clear_loop

        ; copy initialised data: TBLPTR = &cinit
        movlw   low(_cinit)
        movwf   _TBLPTRL, a
        movlw   high(_cinit)
        movwf   _TBLPTRH, a
        movlw   upper(_cinit)
        movwf   _TBLPTRU, a
        tblrd*+
        movff   _TABLAT, entry_count
        tblrd*+
        movff   _TABLAT, (entry_count + 1)
        bra     entry_loop_dec
entry_loop:
        tblrd*+
        movff   _TABLAT, src_ptr
        tblrd*+
        movff   _TABLAT, (src_ptr + 1)
        tblrd*+
        movff   _TABLAT, (src_ptr + 2)
        tblrd*+
        tblrd*+
        movff   _TABLAT, _FSR0L
        tblrd*+
        movff   _TABLAT, _FSR0H
        tblrd*+
        tblrd*+
        tblrd*+
        movff   _TABLAT, byte_count
        tblrd*+
        movff   _TABLAT, (byte_count + 1)
        tblrd*+
        tblrd*+
        movff   _TBLPTRL, entry_ptr
        movff   _TBLPTRH, (entry_ptr + 1)
        movff   _TBLPTRU, (entry_ptr + 2)
        movff   src_ptr, _TBLPTRL
        movff   (src_ptr + 1), _TBLPTRH
        movff   (src_ptr + 2), _TBLPTRU
        bra     copy_loop_dec
copy_loop:
        tblrd*+
        movff   _TABLAT, _POSTINC0
copy_loop_dec:
        decf    byte_count, f, a
        bc      copy_loop
        decf    (byte_count + 1), f, a
        bc      copy_loop
        movff   entry_ptr, _TBLPTRL
        movff   (entry_ptr + 1), _TBLPTRH
        movff   (entry_ptr + 2), _TBLPTRU
entry_loop_dec:
        decf    entry_count, f, a
        bc      entry_loop
        decf    (entry_count + 1), f, a
        bc      entry_loop
    __endasm;

    main();

    __asm
lockup:
        bra     lockup
    __endasm;
}
