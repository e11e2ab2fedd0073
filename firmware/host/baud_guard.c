/*
 * baud_guard.c - the wire speed, emulated on a pty (armsim.h).
 *
 * A pty carries bytes at any speed; its termios speed is only a number the
 * two ends can read. armsim writes its own --baud there at start, so a
 * client that sets no speed agrees with it, and compares it before taking
 * bytes in: when a client has set another speed (pyserial always sets one),
 * what the client sends is discarded, as a UART at the wrong rate sees only
 * framing errors, and what armsim would send goes out as 0x00 bytes (a slow
 * start bit read by a fast receiver). So a console at 115200 gets no answer
 * from `armsim --baud 9600`, as it would from a real board at 9600.
 * --baud 0 (unpaced), a rate termios has no constant for, and --fd on a
 * pipe or socket enforce nothing.
 */
#define _GNU_SOURCE
#include <termios.h>
#include <unistd.h>

#include "armsim.h"

static speed_t wanted;
static int enforced;

static speed_t speed_constant(long baud)
{
    switch (baud) {
    case 1200: return B1200;
    case 2400: return B2400;
    case 4800: return B4800;
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    default: return B0;
    }
}

void baud_guard_init(int fd, long baud)
{
    struct termios t;
    wanted = speed_constant(baud);
    enforced = 0;
    if (wanted == B0 || !isatty(fd) || tcgetattr(fd, &t) != 0)
        return;
    cfsetispeed(&t, wanted);
    cfsetospeed(&t, wanted);
    enforced = tcsetattr(fd, TCSANOW, &t) == 0;
}

int baud_guard_matches(int fd)
{
    struct termios t;
    if (!enforced || tcgetattr(fd, &t) != 0)
        return 1;
    return cfgetospeed(&t) == wanted;
}
