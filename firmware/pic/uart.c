/*
 * USART on RC6 (TX) / RC7 (RX).  Single-producer single-consumer rings with
 * 8-bit indices, so neither side ever disables interrupts: the servo ISR's
 * latency stays fixed.
 */
#include <stdint.h>
#include "pic18f452.h"
#include "uart.h"
#include "core.h"

static volatile uint8_t rx_buf[UART_RX_SIZE];
static volatile uint8_t rx_head, rx_tail;     /* head: ISR writes, tail: main */
static volatile uint8_t tx_buf[UART_TX_SIZE];
static volatile uint8_t tx_head, tx_tail;     /* head: main writes, tail: ISR */
volatile uint8_t uart_rx_overflows;

void uart_init(void)
{
    rx_head = rx_tail = tx_head = tx_tail = 0;
    TRISCbits.TRISC6 = 0;               /* TX drives the pin */
    TRISCbits.TRISC7 = 1;
    SPBRG = UART_SPBRG;
    TXSTA = UART_BRGH ? 0x24 : 0x20;    /* TXEN, async, BRGH */
    RCSTA = 0x90;                       /* SPEN, CREN */
    IPR1bits.RCIP = 0;                  /* low priority */
    IPR1bits.TXIP = 0;
    PIE1bits.RCIE = 1;
    PIE1bits.TXIE = 0;
}

uint8_t uart_rx(uint8_t *b)
{
    uint8_t t = rx_tail;
    if (t == rx_head)
        return 0;
    *b = rx_buf[t & (UART_RX_SIZE - 1)];
    rx_tail = t + 1;
    return 1;
}

void hal_tx_byte(uint8_t b)
{
    uint8_t h = tx_head;
    /* full: wait for the TX interrupt to drain (one byte time, ~87 us at
     * 115200); bounded so a stuck transmitter cannot hang the main loop */
    uint16_t spin = 0;
    while ((uint8_t)(h - tx_tail) >= UART_TX_SIZE) {
        if (++spin == 0)
            return;                     /* ~65k polls: give up, drop the byte */
    }
    tx_buf[h & (UART_TX_SIZE - 1)] = b;
    tx_head = h + 1;
    PIE1bits.TXIE = 1;
}

void uart_isr(void)
{
    while (PIR1bits.RCIF) {
        uint8_t b = RCREG;
        uint8_t h = rx_head;
        if ((uint8_t)(h - rx_tail) < UART_RX_SIZE) {
            rx_buf[h & (UART_RX_SIZE - 1)] = b;
            rx_head = h + 1;
        } else {
            uart_rx_overflows++;
        }
    }
    if (RCSTAbits.OERR) {               /* clear overrun: restart the receiver */
        RCSTAbits.CREN = 0;
        RCSTAbits.CREN = 1;
        uart_rx_overflows++;
    }
    if (PIE1bits.TXIE && PIR1bits.TXIF) {
        uint8_t t = tx_tail;
        if (t != tx_head) {
            TXREG = tx_buf[t & (UART_TX_SIZE - 1)];
            tx_tail = t + 1;
        } else {
            PIE1bits.TXIE = 0;
        }
    }
}
