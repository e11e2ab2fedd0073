/*
 * frame.c - binary frame receiver and sender.
 *
 * The receiver keeps the raw bytes of the frame in progress (at most
 * 4 + 48 + 2 = 54). Any failure (length > 48, bad CRC, idle timeout) drops
 * only the sync byte and rescans the buffered bytes for the next 0xA5, so a
 * corrupted or truncated frame never swallows the good frame behind it.
 * Bytes skipped by a rescan are discarded: they belonged to a broken frame.
 * The rescan is a loop over the buffer, not recursion.
 */
#include "frame.h"
#include "crc16.h"
#include "config.h"
#include "stats.h"
#include "binary.h"
#include "core.h"

#define FRAME_OVERHEAD 6u /* sync, len, seq, type, crc lo, crc hi */

static uint8_t buf[FRAME_MAX_PAYLOAD + FRAME_OVERHEAD];
static uint8_t count;
static uint8_t idle;
static uint16_t tx_crc;

void frame_init(void)
{
    count = 0;
    idle = 0;
}

uint8_t frame_busy(void) { return count != 0; }

/* Drop buf[0 .. from-1], then everything up to the next sync byte. */
static void drop_until_sync(uint8_t from)
{
    uint8_t i = from;
    uint8_t j = 0;
    while (i < count && buf[i] != FRAME_SYNC)
        i++;
    while (i < count)
        buf[j++] = buf[i++];
    count = j;
}

/* Handle every complete or broken frame at the start of the buffer. */
static void process(void)
{
    uint8_t len;
    uint8_t total;
    uint8_t i;
    uint16_t crc;

    while (count >= 2) {
        len = buf[1];
        if (len > FRAME_MAX_PAYLOAD) {
            stats.other_errors++;
            frame_send_nak(0, NAK_LENGTH);
            drop_until_sync(1);
            continue;
        }
        total = (uint8_t)(len + FRAME_OVERHEAD);
        if (count < total)
            return;
        crc = CRC16_INIT;
        for (i = 1; i < (uint8_t)(len + 4u); i++)
            crc = crc16_update(crc, buf[i]);
        if ((uint8_t)(crc & 0xFFu) != buf[len + 4u] || (uint8_t)(crc >> 8) != buf[len + 5u]) {
            stats.crc_errors++;
            frame_send_nak(buf[2], NAK_CRC);
            drop_until_sync(1);
            continue;
        }
        binary_handle(buf[2], buf[3], &buf[4], len);
        drop_until_sync(total);
    }
}

void frame_rx(uint8_t b)
{
    if (count == 0 && b != FRAME_SYNC)
        return;
    buf[count++] = b;
    idle = 0;
    process();
}

void frame_tick(void)
{
    if (count == 0)
        return;
    idle++;
    if (idle < FRAME_IDLE_TICKS)
        return;
    idle = 0;
    stats.other_errors++;
    frame_send_nak(count >= 3 ? buf[2] : 0, NAK_TIMEOUT);
    drop_until_sync(1);
    process();
}

void frame_send_byte(uint8_t b)
{
    tx_crc = crc16_update(tx_crc, b);
    hal_tx_byte(b);
}

void frame_send_begin(uint8_t seq, uint8_t type, uint8_t len)
{
    hal_tx_byte(FRAME_SYNC);
    tx_crc = CRC16_INIT;
    frame_send_byte(len);
    frame_send_byte(seq);
    frame_send_byte(type);
}

void frame_send_u16(uint16_t v)
{
    frame_send_byte((uint8_t)(v & 0xFFu));
    frame_send_byte((uint8_t)(v >> 8));
}

void frame_send_end(void)
{
    uint16_t crc = tx_crc;
    hal_tx_byte((uint8_t)(crc & 0xFFu));
    hal_tx_byte((uint8_t)(crc >> 8));
}

void frame_send_nak(uint8_t seq, uint8_t reason)
{
    frame_send_begin(seq, MSG_NAK, 1);
    frame_send_byte(reason);
    frame_send_end();
}
