/* PIC18F452 USART: 8N1, interrupt-driven RX and TX rings (low priority). */
#ifndef PIC_UART_H
#define PIC_UART_H
#include <stdint.h>

#ifndef BAUD
#define BAUD 115200
#endif

/* 40 MHz Fosc.  The 18F452 has no 16-bit BRG; actual rates and errors:
 *   115200: BRGH=1 SPBRG=21  -> 113636 baud, -1.36 %
 *    38400: BRGH=1 SPBRG=64  ->  38462 baud, +0.16 %
 *     9600: BRGH=0 SPBRG=64  ->   9615 baud, +0.16 %   */
#if BAUD == 115200
#define UART_BRGH 1
#define UART_SPBRG 21
#elif BAUD == 38400
#define UART_BRGH 1
#define UART_SPBRG 64
#elif BAUD == 9600
#define UART_BRGH 0
#define UART_SPBRG 64
#else
#error "BAUD must be 9600, 38400 or 115200"
#endif

#define UART_RX_SIZE 128u               /* powers of two */
#define UART_TX_SIZE 64u

void uart_init(void);
/* next received byte into *b; returns 0 when the ring is empty */
uint8_t uart_rx(uint8_t *b);
extern volatile uint8_t uart_rx_overflows;   /* bytes lost: ring full or OERR */
void uart_isr(void);                    /* called from the low-priority ISR */

#endif
