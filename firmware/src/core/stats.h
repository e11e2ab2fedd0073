/* stats.h - the counters reported by the binary STATUS message (all wrap at 65536). */
#ifndef CORE_STATS_H
#define CORE_STATS_H

#include <stdint.h>

struct core_stats {
    uint16_t frames_ok;    /* binary frames accepted (CRC, type and length good) */
    uint16_t crc_errors;   /* binary frames with a bad CRC */
    uint16_t other_errors; /* binary: bad length, unknown type, bad payload, timeout */
    uint16_t ascii_errors; /* SSC-32 lines discarded as invalid */
    uint16_t frame_count;  /* 20 ms frame ticks since boot */
};

extern struct core_stats stats;

void stats_init(void);

#endif
