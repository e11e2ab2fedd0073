/*
 * ssc32.c - SSC-32 subset parser and executor.
 *
 * Grammar of one line (case-insensitive, spaces between tokens and between a
 * letter and its number are free, LF ignored, ESC cancels, CR ends):
 *   line    := { group-cmd | 'T' num | 'Q' | 'QP' num | 'STOP' num | 'VER' } CR
 *   group-cmd := '#' num 'P' num [ 'S' num ]
 * A line is checked entirely before anything happens: if any part is invalid
 * (unknown letter, missing number, channel > 5, too many queries, a byte
 * outside 7-bit text) the whole line is discarded at CR and counted, with no
 * reply, like the SSC-32. At CR a valid line runs in this order: STOPs, then
 * the group move (all its channels start and end together; the slowest of
 * T, each channel's S and each channel's slew limit wins), then the replies to Q / QP / VER in the order
 * they were typed.
 */
#include "ssc32.h"
#include "motion.h"
#include "limits.h"
#include "watchdog.h"
#include "stats.h"
#include "config.h"
#include "core.h"

/* parser states */
#define ST_IDLE 0u    /* between tokens */
#define ST_NUM 1u     /* reading the number of field `field` */
#define ST_WANT_P 2u  /* after '#n', a 'P' must follow */
#define ST_AFTER_Q 3u /* after 'Q': 'P' makes it QP */
#define ST_AFTER_S 4u /* after 'S': digit = speed, 'T' = STOP */
#define ST_WORD 5u    /* matching the rest of a keyword */
#define ST_BAD 6u     /* line is invalid: wait for CR */

/* number fields */
#define F_CH 0u
#define F_PW 1u
#define F_SPEED 2u
#define F_TIME 3u
#define F_QP 4u
#define F_STOP 5u

/* query codes: 0..5 = QP of that channel */
#define Q_STATUS 0x40u
#define Q_VER 0x41u

#define NO_CH 0xFFu

static uint8_t state;
static uint8_t field;
static uint8_t digits;
static uint16_t value;
static uint8_t word_at;   /* index into word[] of the next expected letter */
static uint8_t word_kind; /* F_STOP or Q_VER */
static uint8_t channel;   /* channel of the group command being typed */

/* the pending line */
static uint8_t move_mask;
static uint8_t stop_mask;
static uint16_t pw[CORE_NUM_CHANNELS];
static uint16_t speed[CORE_NUM_CHANNELS];
static uint16_t time_ms;
static uint8_t queries[SSC_MAX_QUERIES];
static uint8_t nqueries;

static const char version_text[] = "ARMFW ";
static const char revision_text[] = FW_REVISION;
static const char word_stop[] = "STOP";
static const char word_ver[] = "VER";

static void reset_line(void)
{
    uint8_t ch;
    state = ST_IDLE;
    channel = NO_CH;
    move_mask = 0;
    stop_mask = 0;
    time_ms = 0;
    nqueries = 0;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        speed[ch] = 0;
}

void ssc32_init(void)
{
    reset_line();
}

static void add_query(uint8_t q)
{
    if (nqueries >= SSC_MAX_QUERIES) {
        state = ST_BAD;
        return;
    }
    queries[nqueries++] = q;
}

static void want_number(uint8_t f)
{
    field = f;
    digits = 0;
    value = 0;
    state = ST_NUM;
}

/* A number is complete: store it where its letter said. */
static void end_number(void)
{
    state = ST_IDLE;
    switch (field) {
    case F_CH:
        if (value >= CORE_NUM_CHANNELS) {
            state = ST_BAD;
            return;
        }
        channel = (uint8_t)value;
        state = ST_WANT_P;
        break;
    case F_PW:
        pw[channel] = value;
        move_mask |= (uint8_t)(1u << channel);
        break;
    case F_SPEED:
        speed[channel] = value;
        break;
    case F_TIME:
        time_ms = value;
        break;
    case F_QP:
    case F_STOP:
        if (value >= CORE_NUM_CHANNELS) {
            state = ST_BAD;
            return;
        }
        if (field == F_QP)
            add_query((uint8_t)value);
        else
            stop_mask |= (uint8_t)(1u << value);
        break;
    default:
        state = ST_BAD;
        break;
    }
}

static void send_text(const char *s)
{
    uint8_t i;
    for (i = 0; s[i] != 0; i++)
        hal_tx_byte((uint8_t)s[i]);
}

static void send_digit_number(uint8_t v)
{
    if (v >= 100u)
        hal_tx_byte((uint8_t)('0' + v / 100u));
    if (v >= 10u)
        hal_tx_byte((uint8_t)('0' + (v / 10u) % 10u));
    hal_tx_byte((uint8_t)('0' + v % 10u));
}

static void send_version(void)
{
    send_text(version_text);
    send_digit_number(FW_VERSION_MAJOR);
    hal_tx_byte('.');
    send_digit_number(FW_VERSION_MINOR);
    hal_tx_byte('.');
    send_digit_number(FW_VERSION_PATCH);
    hal_tx_byte('+');
    send_text(revision_text);
    hal_tx_byte('\r');
}

/* Milliseconds channel ch needs from where it is to `to` at `us_per_s`. */
static uint16_t speed_ms(uint8_t ch, uint16_t to, uint16_t us_per_s)
{
    uint16_t from = motion_position(ch);
    uint16_t delta = (to > from) ? (uint16_t)(to - from) : (uint16_t)(from - to);
    uint32_t ms;
    if (us_per_s == 0)
        return 0; /* S0: no speed limit */
    ms = ((uint32_t)delta * 1000u + us_per_s - 1u) / us_per_s;
    return ms > 0xFFFFu ? 0xFFFFu : (uint16_t)ms;
}

static void run_group(void)
{
    uint8_t ch;
    uint8_t bit;
    uint16_t ms = time_ms;
    uint16_t t;
    uint16_t n;
    uint16_t slew_n = 0; /* frames the slowest channel's slew limit needs */

    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        bit = (uint8_t)(1u << ch);
        if ((move_mask & bit) && pw[ch] != 0) {
            pw[ch] = limits_clamp(ch, pw[ch]);
            t = speed_ms(ch, pw[ch], speed[ch]);
            if (t > ms)
                ms = t;
            slew_n = motion_slew_frames(ch, pw[ch], slew_n);
        }
    }
    n = motion_ms_to_frames(ms);
    if (slew_n > n)
        n = slew_n;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        bit = (uint8_t)(1u << ch);
        if (!(move_mask & bit))
            continue;
        if (pw[ch] == 0)
            motion_limp(ch);
        else
            motion_start(ch, pw[ch], n);
    }
}

static uint8_t moves_anything(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if ((move_mask & (uint8_t)(1u << ch)) && pw[ch] != 0)
            return 1;
    return 0;
}

static void end_line(void)
{
    uint8_t ch;
    uint8_t i;
    uint8_t q;

    if (state == ST_NUM) {
        if (digits == 0)
            state = ST_BAD;
        else
            end_number();
    } else if (state == ST_AFTER_Q) {
        add_query(Q_STATUS);
        if (state == ST_AFTER_Q)
            state = ST_IDLE;
    }
    /* a tripped watchdog blocks ASCII moves too: only the binary host that
     * enabled it can clear it */
    if (state != ST_IDLE || (watchdog_tripped() && moves_anything())) {
        stats.ascii_errors++;
        reset_line();
        return;
    }
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        if (stop_mask & (uint8_t)(1u << ch))
            motion_hold(ch);
    run_group();
    for (i = 0; i < nqueries; i++) {
        q = queries[i];
        if (q == Q_STATUS)
            hal_tx_byte(motion_moving() ? '+' : '.');
        else if (q == Q_VER)
            send_version();
        else
            hal_tx_byte((uint8_t)(motion_output(q) / 10u));
    }
    reset_line();
}

static uint8_t is_digit(uint8_t c) { return c >= '0' && c <= '9'; }

/* value = value * 10 + digit, saturating at 65535 (then clamped like any pulse) */
static void add_digit(uint8_t c)
{
    uint8_t d = (uint8_t)(c - '0');
    if (value > 6553u || (value == 6553u && d > 5u))
        value = 0xFFFFu;
    else
        value = (uint16_t)(value * 10u + d);
    digits++;
}

/* One character while between tokens (also re-entered after a number). */
static void idle_char(uint8_t c)
{
    switch (c) {
    case ' ':
        return;
    case '#':
        channel = NO_CH;
        want_number(F_CH);
        return;
    case 'T':
        want_number(F_TIME);
        return;
    case 'Q':
        state = ST_AFTER_Q;
        return;
    case 'S':
        state = ST_AFTER_S;
        return;
    case 'V':
        word_kind = Q_VER;
        word_at = 1;
        state = ST_WORD;
        return;
    default:
        state = ST_BAD;
        return;
    }
}

void ssc32_rx(uint8_t c)
{
    if (c == SSC_ESC) {
        reset_line();
        return;
    }
    if (c == '\n')
        return;
    if (c == '\r') {
        end_line();
        return;
    }
    if (c == '\t')
        c = ' ';
    if (c >= 'a' && c <= 'z')
        c = (uint8_t)(c - 'a' + 'A');
    if (c < 0x20u || c > 0x7Eu)
        state = ST_BAD;

    switch (state) {
    case ST_BAD:
        return;
    case ST_NUM:
        if (is_digit(c)) {
            add_digit(c);
            return;
        }
        if (digits == 0) {
            if (c != ' ')
                state = ST_BAD;
            return; /* spaces between a letter and its number */
        }
        end_number();
        if (state == ST_IDLE)
            idle_char(c);
        else if (state == ST_WANT_P && c != ' ') {
            if (c == 'P')
                want_number(F_PW);
            else
                state = ST_BAD;
        }
        return;
    case ST_WANT_P:
        if (c == 'P')
            want_number(F_PW);
        else if (c != ' ')
            state = ST_BAD;
        return;
    case ST_AFTER_Q:
        if (c == ' ')
            return;
        if (c == 'P') {
            want_number(F_QP);
            return;
        }
        state = ST_IDLE;
        add_query(Q_STATUS);
        if (state == ST_IDLE)
            idle_char(c);
        return;
    case ST_AFTER_S:
        if (c == ' ')
            return;
        if (c == 'T') {
            word_kind = F_STOP;
            word_at = 2;
            state = ST_WORD;
            return;
        }
        if (is_digit(c) && channel != NO_CH && (move_mask & (uint8_t)(1u << channel))) {
            want_number(F_SPEED);
            add_digit(c);
            return;
        }
        state = ST_BAD;
        return;
    case ST_WORD:
        if (word_kind == Q_VER) {
            if (c != (uint8_t)word_ver[word_at]) {
                state = ST_BAD;
                return;
            }
            word_at++;
            if (word_ver[word_at] == 0) {
                state = ST_IDLE;
                add_query(Q_VER);
            }
        } else {
            if (c != (uint8_t)word_stop[word_at]) {
                state = ST_BAD;
                return;
            }
            word_at++;
            if (word_stop[word_at] == 0)
                want_number(F_STOP);
        }
        return;
    default: /* ST_IDLE */
        idle_char(c);
        return;
    }
}
