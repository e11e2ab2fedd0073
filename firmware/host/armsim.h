/*
 * armsim.h - the parts of the simulated arm around the core (armsim.c):
 * the EEPROM image, the "real servos" model, the baud emulation and the
 * SSC-32-only mode. See firmware/README.md, "The simulated arm".
 */
#ifndef HOST_ARMSIM_H
#define HOST_ARMSIM_H

#include <stdint.h>
#include <stdio.h>

/* sim_eeprom.c: the board's 256-byte data EEPROM. With a path, a file that
 * survives armsim (a power cycle is a restart with the same file; a missing
 * or short file reads as blank 0xFF bytes); without, a blank image in RAM.
 * Returns 0 and prints why when the file cannot be used. */
int sim_eeprom_open(const char *path);

/* servo_model.c: what each simulated servo physically does with a pulse.
 * Defaults: centre 1500 us, 10 us per degree, direction +1 (the console's
 * default calibration, so the arm is calibrated by construction). */
void servo_model_defaults(void);
void servo_model_miscalibrate(uint32_t seed);
int servo_model_load(const char *path); /* 0 and a message on a bad file */
/* The servo horn's angle, degrees from its true centre, for a pulse. */
double servo_model_angle(uint8_t ch, uint16_t pulse_us);
/* Writes "frame=<n> pulses=... deg=..." to path atomically (tmp + rename). */
void servo_model_report(const char *path, unsigned long frame, const uint16_t *pulses, const uint16_t *resting);
void servo_model_describe(FILE *out);

/* baud_guard.c: on a pty, the wire speed is only advisory; armsim sets the
 * pty to its own --baud and treats a client that set another speed like a
 * UART at the wrong rate: what it sends is lost, what it gets is garbage. */
void baud_guard_init(int fd, long baud);
int baud_guard_matches(int fd); /* 1 when the speeds agree (or nothing is enforced) */

#endif
