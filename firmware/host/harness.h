/*
 * harness.h - the host unit tests' view of the firmware core: bytes in, ticks,
 * pulses out, replies captured from hal_tx_byte(), binary frames built with an
 * independent CRC (so the core's CRC is checked against a second
 * implementation) and the STATUS reply decoded.
 */
#ifndef HOST_HARNESS_H
#define HOST_HARNESS_H

#include <stdint.h>

extern uint8_t tx[8192];  /* every reply byte since the last reset (tests may rewind tx_len) */
extern unsigned tx_len;

extern uint8_t eeprom[256]; /* the board's data EEPROM (hal_eeprom_read/write) */
extern unsigned eeprom_writes; /* bytes written since the test started counting */
extern int eeprom_stuck;       /* non-zero: writes are counted but change nothing (a worn-out cell) */

void reset(void);                              /* a blank (0xFF) EEPROM, then power_cycle() */
void power_cycle(void);                        /* core_init() keeping the EEPROM, an empty reply buffer */
void feed(const uint8_t *b, unsigned n);
void send_text(const char *s);                 /* SSC-32 text */
void ticks(unsigned n);                        /* n frame ticks */
uint16_t ref_crc(const uint8_t *p, unsigned n);
unsigned make_frame(uint8_t *out, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len);
void send_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len);
void put16(uint8_t *p, uint16_t v);
uint16_t get16(const uint8_t *p);
void set_targets(uint8_t seq, const uint16_t pw[6], uint16_t ms);
void set_all(uint8_t seq, uint16_t pw, uint16_t ms);
void slew_cfg(uint8_t seq, const uint16_t us[6]);
void slew_all(uint8_t seq, uint16_t us);
/* Is tx[at..] a well formed board frame of this seq/type? Its payload length, or -1. */
int reply_at(unsigned at, uint8_t seq, uint8_t type);
int is_ack(unsigned at, uint8_t seq);
int is_nak(unsigned at, uint8_t seq, uint8_t reason);

struct status {
    uint16_t pulse[6], target[6];
    uint8_t flags;
    uint16_t wd_ms, frames_ok, crc_errors, other_errors, ascii_errors, frame_count;
    uint8_t ver[3];
    uint16_t seq_ref; /* 0xFFFF: none */
    uint32_t revision; /* the git revision's first 8 hex digits, 0 = unknown */
};

extern struct status st;

/* Ask for STATUS with this SEQ and decode it into st; 1 when a valid STATUS
 * came back. (A STATUS_REQ is a frame like any other to the sequence rule:
 * the sequence tests choose its SEQ; get_status() uses 0xEE.) */
int status_at(uint8_t seq);
int get_status(void);

#endif
