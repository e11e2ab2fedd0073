/*
 * Frame table builder for the CCP1/TMR1 servo ISR (pwm_isr.asm).
 *
 * Runs in the main loop once per frame; the ISR only walks the table.  All
 * times are in TMR1 ticks = instruction cycles = 0.1 us.  Channels are
 * sorted by width; equal widths share one falling edge.  An edge closer than
 * PWM_SPIN_LIMIT cycles to the previous one cannot use a fresh compare match
 * (the ISR would still be running), so the ISR busy-waits for it with a
 * 3-cycle loop; its position is then exact to +-1.5 cycles.  An edge closer
 * than the shortest spin (PWM_SPIN_FIRST+3 = 2.4 us after a compare-fired
 * edge, PWM_SPIN_CHAIN+3 = 1.6 us after a spin-fired one) shares the previous
 * edge when that is nearer; two compare-fired widths 1.1-1.2 us apart share
 * one edge at their midpoint.  Worst case error: 1.0 us, and only when widths
 * are within 2.4 us of each other; otherwise every edge is exact to +-0.2 us.
 */
#include <stdint.h>
#include "pic18f452.h"
#include "pwm.h"

#define F_LAST  0x01
#define F_SPIN  0x02
#define F_FRAME 0x04

/* keep in sync with pwm_isr.asm (measured in gpsim: firmware/sim) */
#define PWM_SPIN_FIRST 21
#define PWM_SPIN_CHAIN 13
#define PWM_SPIN_LIMIT 80       /* compare path needs < 60 cycles incl. latency */
#define PWM_FILLER     50000U   /* three fillers + remainder complete the frame */

#define PWM_MAXREC 12
#define REC 4

/* owned by pwm_isr.asm (access bank) */
extern volatile uint8_t pwm_nextlat, pwm_ptrl, pwm_ptrh, pwm_basel, pwm_baseh;
extern volatile uint8_t pwm_pendl, pwm_pendh, pwm_pend;

static uint8_t tab0[PWM_MAXREC * REC];
static uint8_t tab1[PWM_MAXREC * REC];
static uint8_t wsel;                    /* table to build next: 0 -> tab0 */

/* build a table for widths us[0..5] into t */
static void build(uint8_t *t, const uint16_t *us)
{
    uint16_t ticks[PWM_CHANNELS];
    uint8_t order[PWM_CHANNELS];
    uint8_t n_act = 0, i, j, ch, latb = 0, n, prev_spin = 0, base;
    uint16_t t_cc = 0, t_act = 0, T, g, d;
    uint8_t *r;

    for (ch = 0; ch < PWM_CHANNELS; ch++) {
        uint16_t w = us[ch];
        if (w == 0)
            continue;
        if (w > 3000)                   /* the core clamps; this only bounds the table */
            w = 3000;
        if (w < 100)
            w = 100;
        ticks[ch] = w * 10U;
        latb |= (uint8_t)(1U << ch);
        /* insertion sort by width */
        j = n_act;
        while (j > 0 && ticks[order[j - 1]] > ticks[ch]) {
            order[j] = order[j - 1];
            j--;
        }
        order[j] = ch;
        n_act++;
    }

    r = t;                              /* record 0: frame start, rising edges */
    r[0] = F_FRAME;
    r[3] = latb;
    n = 1;
    for (i = 0; i < n_act; i++) {
        ch = order[i];
        T = ticks[ch];
        latb &= (uint8_t)~(1U << ch);
        g = T - t_act;                  /* sorted: >= 0 up to one rounding */
        base = prev_spin ? PWM_SPIN_CHAIN : PWM_SPIN_FIRST;
        if ((int16_t)g <= 0 || 2U * g <= base + 3U) {
            /* nearer to the previous edge than the shortest spin: share it */
            if (!prev_spin && g > 10) {
                /* more than 1 us apart: move the shared (compare-fired) edge
                 * to the midpoint so neither channel is off by more than
                 * g/2 <= 0.6 us; the record before r holds its delta */
                uint8_t h = (uint8_t)(g / 2U);
                d = (uint16_t)(r[1 - REC] | ((uint16_t)r[2 - REC] << 8)) + h;
                r[1 - REC] = (uint8_t)d;
                r[2 - REC] = (uint8_t)(d >> 8);
                t_cc += h;
                t_act += h;
            }
            r[3] = latb;
            continue;
        }
        if (g < PWM_SPIN_LIMIT) {
            uint8_t k = 1;
            if (g > base + 3)
                k = (uint8_t)((g - base + 1) / 3);
            r[0] |= F_SPIN;
            r[1] = k;
            t_act += base + 3U * k;
            prev_spin = 1;
        } else {
            d = T - t_cc;
            r[1] = (uint8_t)d;
            r[2] = (uint8_t)(d >> 8);
            t_cc = T;
            t_act = T;
            prev_spin = 0;
        }
        r += REC;
        n++;
        r[0] = 0;
        r[3] = latb;
    }
    /* fillers: the frame is 4 x 50000 ticks counted from record 0 */
    for (i = 0; i < 3; i++) {
        r[1] = (uint8_t)(i == 0 ? (PWM_FILLER - t_cc) : PWM_FILLER) ;
        r[2] = (uint8_t)((i == 0 ? (PWM_FILLER - t_cc) : PWM_FILLER) >> 8);
        r += REC;
        r[0] = 0;
        r[3] = latb;
    }
    r[0] = F_LAST;
    r[1] = (uint8_t)PWM_FILLER;
    r[2] = (uint8_t)(PWM_FILLER >> 8);
    (void)n;
}

void pwm_schedule(const uint16_t *us)
{
    uint8_t *t;
    uint16_t a;
    /* cancel a table the ISR has not taken yet; after this the ISR cannot
     * swap, so pwm_base is stable and names the table in use */
    pwm_pend = 0;
    a = (uint16_t)tab0;
    t = (pwm_basel == (uint8_t)(a & 0xFF) && pwm_baseh == (uint8_t)(a >> 8)) ? tab1 : tab0;
    build(t, us);
    a = (uint16_t)t;
    pwm_pendl = (uint8_t)(a & 0xFF);
    pwm_pendh = (uint8_t)(a >> 8);
    pwm_pend = 1;
}

void pwm_init(void)
{
    static const uint16_t off[PWM_CHANNELS] = { 0, 0, 0, 0, 0, 0 };
    LATB = 0;
    TRISB = 0xC0;                       /* RB0..RB5 outputs */
    uint16_t a = (uint16_t)tab0;

    build(tab0, off);
    pwm_basel = pwm_ptrl = (uint8_t)(a & 0xFF);
    pwm_baseh = pwm_ptrh = (uint8_t)(a >> 8);
    pwm_nextlat = tab0[3];
    pwm_pend = 0;
    pwm_frame = 0;

    T1CON = 0x00;                       /* TMR1 off, Fosc/4, 1:1 */
    TMR1H = 0;
    TMR1L = 0;
    CCPR1H = 0x10;                      /* first frame start after ~0.4 ms */
    CCPR1L = 0x00;
    CCP1CON = 0x0A;                     /* compare: software interrupt only */
    IPR1bits.CCP1IP = 1;                /* high priority */
    PIR1bits.CCP1IF = 0;
    PIE1bits.CCP1IE = 1;
    T1CONbits.TMR1ON = 1;
}
