/*
 * motion.c - linear interpolation of the six channels.
 *
 * Arrays, not a struct per channel: SDCC copes better with flat arrays and no
 * struct assignment is ever needed. RAM: about 80 bytes.
 *
 * Slew limit: a move never changes a channel's pulse by more than
 * limits_slew(ch) us in one frame, whatever duration it was asked for: a move
 * that would be faster is stretched to ceil(|delta| / limit) frames (a jump,
 * 0 frames, becomes a ramp). motion_start() enforces it for every move, and
 * the two command parsers first stretch a whole group to its slowest channel
 * with motion_slew_frames(), so channels moved together still arrive together
 * on the path the host planned, only later.
 */
#include "motion.h"
#include "limits.h"
#include "core.h"
#include "config.h"

static uint16_t pos[CORE_NUM_CHANNELS];    /* current pulse, us */
static uint16_t target[CORE_NUM_CHANNELS];
static uint16_t step[CORE_NUM_CHANNELS];   /* whole us per frame */
static uint16_t rem[CORE_NUM_CHANNELS];    /* |delta| % frames */
static uint16_t acc[CORE_NUM_CHANNELS];    /* error accumulator, < frames */
static uint16_t frames[CORE_NUM_CHANNELS]; /* length of the current move */
static uint16_t left[CORE_NUM_CHANNELS];   /* frames still to go, 0 = arrived */
static uint8_t down_mask;                  /* bit ch: moving toward smaller pulses */
static uint8_t on_mask;                    /* bit ch: output on */
static uint8_t started;

void motion_init(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        pos[ch] = limits_park(ch);
        target[ch] = pos[ch];
        left[ch] = 0;
    }
    down_mask = 0;
    on_mask = 0;
    started = 0;
}

static uint16_t distance(uint8_t ch, uint16_t to)
{
    return (to > pos[ch]) ? (uint16_t)(to - pos[ch]) : (uint16_t)(pos[ch] - to);
}

/* ceil(delta / limit) for limit > 0: the fewest frames that keep every step
 * within limit. One 16-bit division: they are slow on the PIC (software). */
static uint16_t frames_at(uint16_t delta, uint16_t limit)
{
    uint16_t n = (uint16_t)(delta / limit);
    if ((uint16_t)(n * limit) != delta)
        n++;
    return n;
}

uint16_t motion_slew_frames(uint8_t ch, uint16_t to, uint16_t n)
{
    uint16_t limit = limits_slew(ch);
    uint16_t delta;
    uint16_t need;
    if (limit == 0)
        return n;
    delta = distance(ch, to);
    if (delta <= limit) /* a streamed step: one frame is enough, no division */
        need = delta ? 1u : 0u;
    else
        need = frames_at(delta, limit);
    return need > n ? need : n;
}

void motion_start(uint8_t ch, uint16_t to, uint16_t n)
{
    uint16_t delta;
    uint16_t s;
    uint16_t limit = limits_slew(ch);
    uint8_t bit = (uint8_t)(1u << ch);

    on_mask |= bit;
    started = 1;
    target[ch] = to;
    if (to == pos[ch] || (n == 0 && limit == 0)) {
        pos[ch] = to;
        left[ch] = 0;
        return;
    }
    delta = distance(ch, to);
    if (to < pos[ch])
        down_mask |= bit;
    else
        down_mask &= (uint8_t)~bit;
    if (n == 0)
        n = frames_at(delta, limit);
    /* one-frame moves (a stream at 50 Hz) need no division: the PIC divides in software */
    s = delta;
    if (n != 1)
        s = (uint16_t)(delta / n);
    /* a frame moves s or s + 1 us (s + 1 when n does not divide delta) */
    if (limit != 0 && (s > limit || (s == limit && (uint16_t)(s * n) != delta))) {
        n = frames_at(delta, limit);
        s = (uint16_t)(delta / n);
    }
    step[ch] = s;
    rem[ch] = 0;
    if (n != 1)
        rem[ch] = (uint16_t)(delta - (uint16_t)(s * n));
    acc[ch] = 0;
    frames[ch] = n;
    left[ch] = n;
}

void motion_retime(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if (left[ch] != 0)
            motion_start(ch, target[ch], left[ch]);
}

void motion_hold(uint8_t ch)
{
    target[ch] = pos[ch];
    left[ch] = 0;
}

void motion_hold_all(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        motion_hold(ch);
}

void motion_limp(uint8_t ch)
{
    motion_hold(ch);
    on_mask &= (uint8_t)~(1u << ch);
}

void motion_clamp_resting(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if (!(on_mask & (uint8_t)(1u << ch))) {
            pos[ch] = limits_clamp(ch, pos[ch]);
            target[ch] = pos[ch];
        }
}

void motion_tick(void)
{
    uint8_t ch;
    uint16_t d;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        if (left[ch] == 0)
            continue;
        d = step[ch];
        acc[ch] = (uint16_t)(acc[ch] + rem[ch]);
        if (acc[ch] >= frames[ch]) {
            acc[ch] = (uint16_t)(acc[ch] - frames[ch]);
            d++;
        }
        if (down_mask & (uint8_t)(1u << ch))
            pos[ch] = (uint16_t)(pos[ch] - d);
        else
            pos[ch] = (uint16_t)(pos[ch] + d);
        left[ch]--;
        if (left[ch] == 0)
            pos[ch] = target[ch]; /* exact by construction; this only guards it */
    }
}

uint16_t motion_position(uint8_t ch) { return pos[ch]; }

uint16_t motion_output(uint8_t ch)
{
    return (on_mask & (uint8_t)(1u << ch)) ? pos[ch] : 0;
}

uint16_t motion_target_out(uint8_t ch)
{
    return (on_mask & (uint8_t)(1u << ch)) ? target[ch] : 0;
}

uint8_t motion_moving(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if (left[ch] != 0)
            return 1;
    return 0;
}

uint8_t motion_all_off(void) { return on_mask == 0; }
uint8_t motion_started(void) { return started; }

uint16_t motion_ms_to_frames(uint16_t ms)
{
    uint16_t n = (uint16_t)(ms / FRAME_MS);
    if (ms % FRAME_MS)
        n++;
    return n;
}
