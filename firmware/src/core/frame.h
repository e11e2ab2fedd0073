/*
 * frame.h - binary framing: 0xA5 LEN SEQ TYPE PAYLOAD[LEN] CRC_LO CRC_HI.
 * Receives (sync, length check, CRC, rescan, idle timeout) and sends frames.
 */
#ifndef CORE_FRAME_H
#define CORE_FRAME_H

#include <stdint.h>

#define FRAME_SYNC 0xA5u

/* NAK reasons */
#define NAK_CRC 1u
#define NAK_LENGTH 2u
#define NAK_TYPE 3u
#define NAK_PAYLOAD 4u
#define NAK_TIMEOUT 5u
#define NAK_STALE 6u /* a SET_TARGETS older than the newest applied one */
#define NAK_LIMITS 7u   /* LIMITS_SET: min >= max, or outside the compiled bounds */
#define NAK_POSITION 8u /* LIMITS_SET: an output that is on sits or goes outside the new limits */
#define NAK_EEPROM 9u   /* LIMITS_SET: the EEPROM did not read back what was written */

void frame_init(void);
uint8_t frame_busy(void);   /* 1 while a frame is partly received */
void frame_rx(uint8_t b);   /* only called with b == FRAME_SYNC or while busy */
void frame_tick(void);      /* idle timeout of a partial frame */

/* Streamed transmission: begin, exactly len payload bytes, end. */
void frame_send_begin(uint8_t seq, uint8_t type, uint8_t len);
void frame_send_byte(uint8_t b);
void frame_send_u16(uint16_t v);
void frame_send_end(void);
void frame_send_nak(uint8_t seq, uint8_t reason);

#endif
