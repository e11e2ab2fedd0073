/*
 * servo_model.c - "real servos" for the simulated arm (armsim.h).
 *
 * A hobby servo's horn angle for a pulse p is direction * (p - centre) /
 * us_per_deg, and no two servos share centre and gain (HS-422: roughly 8-11
 * us per degree, centre anywhere near 1500 us; a horn may be mounted the
 * other way round). By default every channel has the console's default
 * calibration, so the simulated arm is calibrated by construction;
 * --miscalibrate SEED or --servos FILE make it need calibrating, and the
 * angles file (--angles PATH) says where each horn physically is, which a
 * test reads the way a person would look at the arm.
 *
 * The seeded model is deterministic (xorshift32, not rand()), so a seed
 * means the same arm on every machine: offsets of 20-80 us either way, gains
 * of 8.0-11.0 us/deg, and channels 1 and 4 (and any the seed picks) turned
 * round.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../src/core/core.h"
#include "armsim.h"

#define DEFAULT_CENTER_US 1500.0
#define DEFAULT_US_PER_DEG 10.0

static double offset_us[CORE_NUM_CHANNELS];  /* true centre - 1500 */
static double us_per_deg[CORE_NUM_CHANNELS]; /* true gain, > 0 */
static int direction[CORE_NUM_CHANNELS];     /* +1 or -1 */

void servo_model_defaults(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        offset_us[ch] = 0.0;
        us_per_deg[ch] = DEFAULT_US_PER_DEG;
        direction[ch] = 1;
    }
}

static uint32_t next_random(uint32_t *state)
{
    uint32_t x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    return *state = x;
}

void servo_model_miscalibrate(uint32_t seed)
{
    uint32_t state = seed * 2654435761u + 0x9E3779B9u;
    uint8_t ch;
    if (state == 0)
        state = 1;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        double off = 20.0 + (double)(next_random(&state) % 61u); /* 20..80 us */
        offset_us[ch] = (next_random(&state) & 1u) ? off : -off;
        us_per_deg[ch] = 8.0 + (double)(next_random(&state) % 301u) / 100.0; /* 8.00..11.00 */
        direction[ch] = (ch == 1 || ch == 4 || (next_random(&state) % 4u) == 0) ? -1 : 1;
    }
}

/* One line per channel: "<ch> <offset_us> <us_per_deg> <direction>"; '#' starts a comment. */
int servo_model_load(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[256];
    int lineno = 0;
    if (!f) {
        fprintf(stderr, "armsim: cannot open the servo file %s: %s\n", path, strerror(errno));
        return 0;
    }
    while (fgets(line, sizeof line, f)) {
        char *hash = strchr(line, '#');
        int ch, dir, used;
        double off, gain;
        lineno++;
        if (hash)
            *hash = 0;
        if (sscanf(line, " %n", &used) == 0 && line[used] == 0)
            continue; /* blank or comment */
        if (sscanf(line, "%d %lf %lf %d %n", &ch, &off, &gain, &dir, &used) != 4 || line[used] != 0 || ch < 0 ||
            ch >= CORE_NUM_CHANNELS || !(gain > 0.0) || (dir != 1 && dir != -1)) {
            fprintf(stderr, "armsim: %s:%d: want '<channel 0-5> <offset us> <us per deg > 0> <1|-1>'\n", path,
                    lineno);
            fclose(f);
            return 0;
        }
        offset_us[ch] = off;
        us_per_deg[ch] = gain;
        direction[ch] = dir;
    }
    fclose(f);
    return 1;
}

double servo_model_angle(uint8_t ch, uint16_t pulse_us)
{
    return direction[ch] * ((double)pulse_us - (DEFAULT_CENTER_US + offset_us[ch])) / us_per_deg[ch];
}

void servo_model_report(const char *path, unsigned long frame, const uint16_t *pulses, const uint16_t *resting)
{
    char tmp[4096];
    FILE *f;
    uint8_t ch;
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    f = fopen(tmp, "w");
    if (!f)
        return;
    fprintf(f, "frame=%lu pulses=", frame);
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        fprintf(f, ch ? ",%u" : "%u", pulses[ch]);
    fprintf(f, " deg=");
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) /* a limp servo stays where its last pulse left it */
        fprintf(f, ch ? ",%.3f" : "%.3f", servo_model_angle(ch, resting[ch]));
    fprintf(f, "\n");
    if (fclose(f) == 0)
        rename(tmp, path);
}

void servo_model_describe(FILE *out)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++)
        fprintf(out, "servo %u offset_us=%.1f us_per_deg=%.2f direction=%d\n", ch, offset_us[ch], us_per_deg[ch],
                direction[ch]);
}
