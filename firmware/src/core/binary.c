/*
 * binary.c - what each binary message does, the sequence rule, ACK/NAK/STATUS.
 *
 * Sequence rule (PROTOCOL.md, "Sequence rule"). The reference is the SEQ of
 * the newest motion frame applied. A SET_TARGETS is applied only when it is
 * newer: (uint8_t)(seq - reference) is 1..127. 0 is a retry of that very
 * frame after a lost ACK: ACKed again, not applied again. 128..255 is an
 * older frame arriving late (a host retry written after a newer frame):
 * NAK STALE, not applied, because an older target must never replace a newer
 * one. STOP and LIMP are always applied (safety wins) and move the reference
 * forward when they are newer, never back. Every other frame carries the
 * reference along: one more than SEQ_CARRY ahead of it moves it to
 * seq - SEQ_CARRY, so no run of heartbeats and status requests between two
 * motion frames can make the next one look older than the reference.
 * The reference is forgotten at boot, on WATCHDOG_CFG (a host sends one at
 * every connect) and by a watchdog trip: the next motion frame is then
 * applied whatever its SEQ and becomes the reference, so a new host session
 * whose SEQ count restarted is not refused.
 */
#include "binary.h"
#include "frame.h"
#include "motion.h"
#include "limits.h"
#include "limits_store.h"
#include "watchdog.h"
#include "stats.h"
#include "config.h"
#include "core.h"

static uint8_t ref_seq;
static uint8_t ref_set;

void binary_init(void)
{
    ref_set = 0;
    ref_seq = 0;
}

/* How far seq is ahead of the reference, modulo 256. */
static uint8_t seq_ahead(uint8_t seq) { return (uint8_t)(seq - ref_seq); }

static uint8_t motion_is_newer(uint8_t seq)
{
    uint8_t d = seq_ahead(seq);
    return !ref_set || (d != 0 && d <= SEQ_NEWER_MAX);
}

static void take_reference(uint8_t seq)
{
    ref_seq = seq;
    ref_set = 1;
}

static void carry_reference(uint8_t seq)
{
    uint8_t d = seq_ahead(seq);
    if (ref_set && d > SEQ_CARRY && d <= SEQ_NEWER_MAX)
        ref_seq = (uint8_t)(seq - SEQ_CARRY);
}

static uint16_t get_u16(uint8_t *p, uint8_t at)
{
    return (uint16_t)(p[at] | ((uint16_t)p[at + 1u] << 8));
}

/* SET_TARGETS: 6 x u16 pulse (0 = limp), u16 move_ms; all channels
 * together, stretched to the slowest channel's slew limit. */
static void set_targets(uint8_t *p)
{
    uint8_t ch;
    uint16_t to[CORE_NUM_CHANNELS]; /* clamped, 0 = limp */
    uint16_t n = motion_ms_to_frames(get_u16(p, 12));
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        to[ch] = get_u16(p, (uint8_t)(ch * 2u));
        if (to[ch] != 0) {
            to[ch] = limits_clamp(ch, to[ch]);
            n = motion_slew_frames(ch, to[ch], n);
        }
    }
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        if (to[ch] == 0)
            motion_limp(ch);
        else
            motion_start(ch, to[ch], n);
    }
}

/* SLEW_CFG: 6 x u16 us per frame (0 = no limit); moves in progress obey it at once. */
static void set_slew(uint8_t *p)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        limits_set_slew(ch, get_u16(p, (uint8_t)(ch * 2u)));
    motion_retime();
}

/* LIMITS_SET: 6 x { u16 min, u16 max }. Refused unless every channel's
 * window lies within its compiled bounds (narrowing only) and every output
 * that is on, with its target, lies within the new window: the board never
 * jumps a servo to obey new limits, the host moves it first. Resting (off)
 * channels remember a position clamped into the window. Returns a NAK
 * reason, 0 when stored and in force. */
static uint8_t set_limits(uint8_t *p)
{
    uint8_t ch;
    uint16_t at;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        lstore_min[ch] = get_u16(p, (uint8_t)(ch * 4u));
        lstore_max[ch] = get_u16(p, (uint8_t)(ch * 4u + 2u));
    }
    if (!limits_staged_valid())
        return NAK_LIMITS;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        at = motion_output(ch);
        if (at != 0 && (at < lstore_min[ch] || at > lstore_max[ch]))
            return NAK_POSITION;
        at = motion_target_out(ch);
        if (at != 0 && (at < lstore_min[ch] || at > lstore_max[ch]))
            return NAK_POSITION;
    }
    if (!limits_store())
        return NAK_EEPROM;
    motion_clamp_resting();
    return 0;
}

/* LIMITS: u8 table, u8 origin, 6 x { u16 min, u16 max }. */
static void send_limits(uint8_t seq, uint8_t table)
{
    uint8_t ch;
    frame_send_begin(seq, MSG_LIMITS, LIMITS_LEN);
    frame_send_byte(table);
    frame_send_byte(table == LIMITS_TABLE_COMPILED ? LIMITS_FROM_COMPILED : limits_origin());
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        frame_send_u16(table == LIMITS_TABLE_COMPILED ? limits_abs_min(ch) : limits_min(ch));
        frame_send_u16(table == LIMITS_TABLE_COMPILED ? limits_abs_max(ch) : limits_max(ch));
    }
    frame_send_end();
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
    frame_send_u16(ref_set ? (uint16_t)ref_seq : STATUS_NO_SEQ_REF);
    frame_send_u16((uint16_t)(FW_REVISION_NUM & 0xFFFFu));
    frame_send_u16((uint16_t)(FW_REVISION_NUM >> 16));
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
    case MSG_SLEW_CFG:
        return 12;
    case MSG_LIMITS_REQ:
        return 1;
    case MSG_LIMITS_SET:
        return 24;
    default:
        return 0xFF;
    }
}

/* Applies a well-formed frame; returns 0, or the reason to NAK it with. */
static uint8_t apply(uint8_t seq, uint8_t type, uint8_t *p)
{
    uint8_t ch, why;
    switch (type) {
    case MSG_SET_TARGETS:
        if (motion_is_newer(seq)) {
            set_targets(p);
            take_reference(seq);
        } else if (seq_ahead(seq) != 0)
            return NAK_STALE;
        break; /* seq == reference: a retry, answered again only */
    case MSG_STOP:
    case MSG_LIMP:
        if (type == MSG_STOP)
            motion_hold_all();
        else
            for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
                motion_limp(ch);
        if (motion_is_newer(seq))
            take_reference(seq);
        break;
    case MSG_WATCHDOG_CFG:
        watchdog_configure(get_u16(p, 0));
        break;
    case MSG_SLEW_CFG:
        set_slew(p);
        carry_reference(seq);
        break;
    case MSG_LIMITS_SET:
        carry_reference(seq);
        why = set_limits(p);
        if (why)
            return why;
        break;
    default: /* STATUS_REQ, HEARTBEAT, LIMITS_REQ: nothing to change */
        carry_reference(seq);
        break;
    }
    return 0;
}

void binary_handle(uint8_t seq, uint8_t type, uint8_t *p, uint8_t len)
{
    uint8_t want = expected_len(type);
    uint8_t refused;

    if (want == 0xFF) {
        stats.other_errors++;
        frame_send_nak(seq, NAK_TYPE);
        return;
    }
    if (len != want || (type == MSG_LIMITS_REQ && p[0] > LIMITS_TABLE_COMPILED)) {
        stats.other_errors++;
        frame_send_nak(seq, NAK_PAYLOAD);
        return;
    }
    stats.frames_ok++;
    /* a new host session, or one whose frames were lost: forget the reference */
    if (type == MSG_WATCHDOG_CFG || watchdog_tripped())
        ref_set = 0;
    watchdog_feed();
    refused = apply(seq, type, p);
    if (refused)
        frame_send_nak(seq, refused);
    else if (type == MSG_STATUS_REQ)
        send_status(seq);
    else if (type == MSG_LIMITS_REQ)
        send_limits(seq, p[0]);
    else {
        frame_send_begin(seq, MSG_ACK, 0);
        frame_send_end();
    }
}
