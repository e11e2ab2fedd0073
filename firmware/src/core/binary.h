/* binary.h - message types of the binary protocol, the sequence rule and their handler. */
#ifndef CORE_BINARY_H
#define CORE_BINARY_H

#include <stdint.h>

/* host -> board */
#define MSG_SET_TARGETS 0x01u
#define MSG_STOP 0x02u
#define MSG_LIMP 0x03u
#define MSG_STATUS_REQ 0x04u
#define MSG_HEARTBEAT 0x05u
#define MSG_WATCHDOG_CFG 0x06u
#define MSG_SLEW_CFG 0x07u
#define MSG_LIMITS_REQ 0x08u
#define MSG_LIMITS_SET 0x09u
/* board -> host */
#define MSG_ACK 0x80u
#define MSG_NAK 0x81u
#define MSG_STATUS 0x82u
#define MSG_LIMITS 0x83u

#define STATUS_LEN 46u
#define LIMITS_LEN 26u
#define LIMITS_TABLE_IN_FORCE 0u /* LIMITS_REQ: the limits every pulse is clamped to now */
#define LIMITS_TABLE_COMPILED 1u /* LIMITS_REQ: the compiled absolute bounds */
#define STATUS_NO_SEQ_REF 0xFFFFu /* STATUS seq_ref when there is no reference */

/* STATUS flags */
#define FLAG_MOVING 0x01u
#define FLAG_STARTED 0x02u
#define FLAG_WD_ENABLED 0x04u
#define FLAG_WD_TRIPPED 0x08u
#define FLAG_LIMP 0x10u

void binary_init(void);
/* A frame whose CRC checked out; p points at len payload bytes. */
void binary_handle(uint8_t seq, uint8_t type, uint8_t *p, uint8_t len);

#endif
