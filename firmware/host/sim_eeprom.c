/*
 * sim_eeprom.c - the simulated board's data EEPROM (armsim.h).
 *
 * Every write goes to the file at once (pwrite), so whatever the board
 * acknowledged is in the file when the ACK leaves: a test may stop armsim at
 * any moment and start another with the same file, like a power cycle.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "../src/core/eeprom.h"
#include "armsim.h"

static uint8_t image[EEPROM_SIZE];
static int image_fd = -1;

int sim_eeprom_open(const char *path)
{
    ssize_t n;
    memset(image, 0xFF, sizeof image);
    if (!path)
        return 1;
    image_fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (image_fd < 0) {
        fprintf(stderr, "armsim: cannot open the EEPROM image %s: %s\n", path, strerror(errno));
        return 0;
    }
    n = pread(image_fd, image, sizeof image, 0);
    if (n < 0) {
        fprintf(stderr, "armsim: cannot read the EEPROM image %s: %s\n", path, strerror(errno));
        return 0;
    }
    if (n < (ssize_t)sizeof image) { /* new or short: the rest is erased, and the file gets all 256 bytes */
        memset(image + n, 0xFF, sizeof image - (size_t)n);
        if (pwrite(image_fd, image, sizeof image, 0) != (ssize_t)sizeof image) {
            fprintf(stderr, "armsim: cannot write the EEPROM image %s: %s\n", path, strerror(errno));
            return 0;
        }
    }
    return 1;
}

uint8_t hal_eeprom_read(uint8_t addr) { return image[addr]; }

void hal_eeprom_write(uint8_t addr, uint8_t b)
{
    image[addr] = b;
    if (image_fd >= 0 && pwrite(image_fd, &b, 1, addr) != 1)
        fprintf(stderr, "armsim: EEPROM write at %u failed: %s\n", addr, strerror(errno));
}
