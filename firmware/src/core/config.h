/*
 * config.h - build-time constants of the core (version, timing, sizes).
 * Kept in one place so PROTOCOL.md and the code cannot drift apart silently.
 */
#ifndef CORE_CONFIG_H
#define CORE_CONFIG_H

#define FW_VERSION_MAJOR 1
#define FW_VERSION_MINOR 2
#define FW_VERSION_PATCH 0

/* The git revision the firmware was built from: the first 8 hex digits of
 * the commit, as text (VER: "ARMFW 1.2.0+1a2b3c4d") and as a number (STATUS).
 * firmware/Makefile passes both; a build outside git says "unknown" / 0. */
#ifndef FW_REVISION
#define FW_REVISION "unknown"
#endif
#ifndef FW_REVISION_NUM
#define FW_REVISION_NUM 0ul
#endif

/* Frame period in milliseconds (CORE_FRAME_US / 1000). */
#define FRAME_MS 20u

/* A partial binary frame idle for this many frame ticks is dropped with a
 * NAK TIMEOUT: between 40 and 60 ms of silence, i.e. "about 50 ms". */
#define FRAME_IDLE_TICKS 3u

/* Longest binary payload accepted. */
#define FRAME_MAX_PAYLOAD 48u

/* Sequence rule: a SET_TARGETS is newer than the reference when
 * (uint8_t)(seq - reference) is 1..SEQ_NEWER_MAX. Other frames carry the
 * reference along so that it never falls more than SEQ_CARRY behind the
 * newest frame accepted: any number of heartbeats between two motion frames
 * cannot make the next one look old (see PROTOCOL.md, "Sequence rule"). */
#define SEQ_NEWER_MAX 127u
#define SEQ_CARRY 64u

/* SSC-32 queries remembered per line (Q, QP<n>, VER), answered at CR. */
#define SSC_MAX_QUERIES 8u

#endif
