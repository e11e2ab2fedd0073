/*
 * PIC18F452 servo controller: main loop and interrupt setup.
 * 10 MHz crystal, HSPLL -> 40 MHz (10 MIPS).  See README.md.
 */
#include <stdint.h>
#include "pic18f452.h"
#include "core.h"
#include "pwm.h"
#include "uart.h"

#pragma config OSC=HSPLL, OSCS=OFF, PWRT=ON, BOR=ON, BORV=42, WDT=OFF
#pragma config CCP2MUX=ON, STVR=ON, LVP=OFF, DEBUG=OFF
#pragma config CP0=OFF, CP1=OFF, CP2=OFF, CP3=OFF, CPB=OFF, CPD=OFF
#pragma config WRT0=OFF, WRT1=OFF, WRT2=OFF, WRT3=OFF, WRTB=OFF, WRTC=OFF, WRTD=OFF
#pragma config EBTR0=OFF, EBTR1=OFF, EBTR2=OFF, EBTR3=OFF, EBTRB=OFF

/* the high-priority vector (0x0008) is pwm_isr.asm */
void isr_low(void) __interrupt(2)
{
    uart_isr();
}

void main(void)
{
    uint16_t us[CORE_NUM_CHANNELS];
    uint8_t ch, b;

    ADCON1 = 0x07;                      /* PORTA/E digital */
    INTCON = 0;
    RCONbits.IPEN = 1;                  /* two interrupt priorities */
    core_init();
    pwm_init();
    uart_init();
    INTCONbits.GIEH = 1;
    INTCONbits.GIEL = 1;

    for (;;) {
        if (pwm_frame) {
            /* frame start: advance the core, then publish next frame's pulses */
            pwm_frame = 0;
            core_frame_tick();
            for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
                us[ch] = core_pulse_us(ch);
            pwm_schedule(us);
        }
        if (uart_rx(&b))
            core_rx_byte(b);
    }
}
