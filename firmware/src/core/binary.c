/*
 * binary.c - what each binary message does, duplicates, ACK/NAK/STATUS.
 *
 * Duplicate rule: a frame with the same SEQ and TYPE as the last accepted one
 * is a host retry after a lost ACK: it is answered again but not applied
 * again. STOP and LIMP are the exception: they are idempotent and safety
 * wins, so they are applied every time.
 */
#include "binary.h"
#include "frame.h"
#include "motion.h"
#include "limits.h"
#include "watchdog.h"
#include "stats.h"
#include "config.h"
#include "core.h"

static uint8_t last_seq;
static uint8_t last_type;
static uint8_t have_last;

void binary_init(void)
{
    have_last = 0;
    last_seq = 0;
    last_type = 0;
}

static uint16_t get_u16(uint8_t *p, uint8_t at)
{
    return (uint16_t)(p[at] | ((uint16_t)p[at + 1u] << 8));
}

/* SET_TARGETS: 6 x u16 pulse (0 = limp), u16 move_ms; all channels together. */
static void set_targets(uint8_t *p)
{
    uint8_t ch;
    uint16_t pw;
    uint16_t n = motion_ms_to_frames(get_u16(p, 12));
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        pw = get_u16(p, (uint8_t)(ch * 2u));
        if (pw == 0)
            motion_limp(ch);
        else
            motion_start(ch, limits_clamp(ch, pw), n);
    }
}

static void send_status(uint8_t seq)
{
    uint8_t ch;
    uint8_t flags = 0;
    if (motion_moving())
        flags |= FLAG_MOVING;
    if (motion_started())
        flags |= FLAG_STARTED;
    if (watchdog_enabled())
        flags |= FLAG_WD_ENABLED;
    if (watchdog_take_trip_report())
        flags |= FLAG_WD_TRIPPED;
    if (motion_all_off())
        flags |= FLAG_LIMP;

    frame_send_begin(seq, MSG_STATUS, STATUS_LEN);
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        frame_send_u16(motion_output(ch));
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        frame_send_u16(motion_target_out(ch));
    frame_send_byte(flags);
    frame_send_u16(watchdog_timeout_ms());
    frame_send_u16(stats.frames_ok);
    frame_send_u16(stats.crc_errors);
    frame_send_u16(stats.other_errors);
    frame_send_u16(stats.ascii_errors);
    frame_send_u16(stats.frame_count);
    frame_send_byte(FW_VERSION_MAJOR);
    frame_send_byte(FW_VERSION_MINOR);
    frame_send_byte(FW_VERSION_PATCH);
    frame_send_end();
}

/* Expected payload length of a host->board type, or 0xFF when unknown. */
static uint8_t expected_len(uint8_t type)
{
    switch (type) {
    case MSG_SET_TARGETS:
        return 14;
    case MSG_STOP:
    case MSG_LIMP:
    case MSG_STATUS_REQ:
    case MSG_HEARTBEAT:
        return 0;
    case MSG_WATCHDOG_CFG:
        return 2;
    default:
        return 0xFF;
    }
}

static void apply(uint8_t type, uint8_t *p)
{
    uint8_t ch;
    switch (type) {
    case MSG_SET_TARGETS:
        set_targets(p);
        break;
    case MSG_STOP:
        motion_hold_all();
        break;
    case MSG_LIMP:
        for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
            motion_limp(ch);
        break;
    case MSG_WATCHDOG_CFG:
        watchdog_configure(get_u16(p, 0));
        break;
    default: /* STATUS_REQ, HEARTBEAT: nothing to change */
        break;
    }
}

void binary_handle(uint8_t seq, uint8_t type, uint8_t *p, uint8_t len)
{
    uint8_t want = expected_len(type);
    uint8_t duplicate;

    if (want == 0xFF) {
        stats.other_errors++;
        frame_send_nak(seq, NAK_TYPE);
        return;
    }
    if (len != want) {
        stats.other_errors++;
        frame_send_nak(seq, NAK_PAYLOAD);
        return;
    }
    stats.frames_ok++;
    watchdog_feed();
    duplicate = have_last && seq == last_seq && type == last_type;
    if (!duplicate || type == MSG_STOP || type == MSG_LIMP)
        apply(type, p);
    have_last = 1;
    last_seq = seq;
    last_type = type;
    if (type == MSG_STATUS_REQ)
        send_status(seq);
    else {
        frame_send_begin(seq, MSG_ACK, 0);
        frame_send_end();
    }
}
