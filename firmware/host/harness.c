/*
 * harness.c - see harness.h. Everything goes through the public API of
 * core.h, so the tests hold for the PIC build too.
 */
#include <string.h>

#include "../src/core/core.h"
#include "harness.h"

uint8_t tx[8192];
unsigned tx_len;
uint8_t eeprom[256];
unsigned eeprom_writes;
int eeprom_stuck;

uint8_t hal_eeprom_read(uint8_t addr) { return eeprom[addr]; }

void hal_eeprom_write(uint8_t addr, uint8_t b)
{
    if (!eeprom_stuck)
        eeprom[addr] = b;
    eeprom_writes++;
}

void hal_tx_byte(uint8_t b)
{
    if (tx_len < sizeof tx)
        tx[tx_len++] = b;
}

void reset(void)
{
    memset(eeprom, 0xFF, sizeof eeprom);
    power_cycle();
}

void power_cycle(void)
{
    core_init();
    tx_len = 0;
}

void feed(const uint8_t *b, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; i++)
        core_rx_byte(b[i]);
}

void send_text(const char *s) { feed((const uint8_t *)s, (unsigned)strlen(s)); }

void ticks(unsigned n)
{
    while (n--)
        core_frame_tick();
}

/* reference CRC-16/CCITT-FALSE, written differently from the core's */
uint16_t ref_crc(const uint8_t *p, unsigned n)
{
    uint16_t crc = 0xFFFF;
    unsigned i, bit;
    for (i = 0; i < n; i++)
        for (bit = 0; bit < 8; bit++) {
            unsigned in = (p[i] >> (7 - bit)) & 1u;
            unsigned top = (crc >> 15) & 1u;
            crc = (uint16_t)(crc << 1);
            if (in ^ top)
                crc ^= 0x1021;
        }
    return crc;
}

unsigned make_frame(uint8_t *out, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint16_t crc;
    out[0] = 0xA5;
    out[1] = len;
    out[2] = seq;
    out[3] = type;
    if (len)
        memcpy(out + 4, payload, len);
    crc = ref_crc(out + 1, (unsigned)len + 3u);
    out[4 + len] = (uint8_t)crc;
    out[5 + len] = (uint8_t)(crc >> 8);
    return (unsigned)len + 6u;
}

void send_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t f[64];
    feed(f, make_frame(f, seq, type, payload, len));
}

void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

void set_targets(uint8_t seq, const uint16_t pw[6], uint16_t ms)
{
    uint8_t p[14];
    int i;
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, pw[i]);
    put16(p + 12, ms);
    send_frame(seq, 0x01, p, 14);
}

void set_all(uint8_t seq, uint16_t pw, uint16_t ms)
{
    uint16_t v[6];
    int i;
    for (i = 0; i < 6; i++)
        v[i] = pw;
    set_targets(seq, v, ms);
}

void slew_cfg(uint8_t seq, const uint16_t us[6])
{
    uint8_t p[12];
    int i;
    for (i = 0; i < 6; i++)
        put16(p + 2 * i, us[i]);
    send_frame(seq, 0x07, p, 12);
}

void slew_all(uint8_t seq, uint16_t us)
{
    uint16_t v[6];
    int i;
    for (i = 0; i < 6; i++)
        v[i] = us;
    slew_cfg(seq, v);
}

int reply_at(unsigned at, uint8_t seq, uint8_t type)
{
    uint8_t len;
    if (tx_len < at + 6 || tx[at] != 0xA5)
        return -1;
    len = tx[at + 1];
    if (tx_len < at + len + 6u || tx[at + 2] != seq || tx[at + 3] != type)
        return -1;
    if (get16(tx + at + 4 + len) != ref_crc(tx + at + 1, (unsigned)len + 3u))
        return -1;
    return len;
}

int is_ack(unsigned at, uint8_t seq) { return reply_at(at, seq, 0x80) == 0; }

int is_nak(unsigned at, uint8_t seq, uint8_t reason)
{
    return reply_at(at, seq, 0x81) == 1 && tx[at + 4] == reason;
}

struct status st;

int status_at(uint8_t seq)
{
    unsigned at = tx_len;
    const uint8_t *p;
    int i;
    send_frame(seq, 0x04, NULL, 0);
    if (reply_at(at, seq, 0x82) != 46)
        return 0;
    p = tx + at + 4;
    for (i = 0; i < 6; i++) {
        st.pulse[i] = get16(p + 2 * i);
        st.target[i] = get16(p + 12 + 2 * i);
    }
    st.flags = p[24];
    st.wd_ms = get16(p + 25);
    st.frames_ok = get16(p + 27);
    st.crc_errors = get16(p + 29);
    st.other_errors = get16(p + 31);
    st.ascii_errors = get16(p + 33);
    st.frame_count = get16(p + 35);
    memcpy(st.ver, p + 37, 3);
    st.seq_ref = get16(p + 40);
    st.revision = (uint32_t)get16(p + 42) | ((uint32_t)get16(p + 44) << 16);
    tx_len = at; /* the status reply is not part of what the test looks at */
    return 1;
}

int get_status(void) { return status_at(0xEE); }
