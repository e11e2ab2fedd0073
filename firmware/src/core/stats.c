/* stats.c - storage for the error and traffic counters. */
#include "stats.h"

struct core_stats stats;

void stats_init(void)
{
    stats.frames_ok = 0;
    stats.crc_errors = 0;
    stats.other_errors = 0;
    stats.ascii_errors = 0;
    stats.frame_count = 0;
}
