/*
 * armsim.c - the simulated arm: the real firmware core on the host, on a pty.
 *
 *   armsim [--link PATH] [--baud N] [--debug] [--fd N] [--control-fd N]
 *          [--eeprom FILE] [--miscalibrate SEED | --servos FILE] [--angles PATH] [--ssc32-only]
 *
 * Prints the pty slave path alone on the first line of stdout, then runs the
 * core with real 20 ms frames on CLOCK_MONOTONIC. Every event (a byte
 * finishing its trip over the simulated wire, a frame tick) is processed in
 * time order, so a late wake-up never reorders bytes and ticks. Deadlines are
 * absolute (next_tick += 20 ms): no drift. The wait is ppoll() rather than
 * clock_nanosleep() so that input and SIGTERM also wake it.
 *
 * --baud N paces both directions at N/10 bytes/s like a real 8N1 wire
 * (default 115200, 0 = unpaced); what the firmware answers in one event
 * reaches the client in one piece, when its last byte would have. --link
 * PATH makes PATH a symlink to the slave (replaced atomically, removed at
 * exit). --fd N uses an open fd instead of a new pty (prints its tty name,
 * or "fd:N"; EOF on it ends the program).
 * --debug prints "frame=<n> pulses=p0,...,p5" on stderr for every frame in
 * which an output changed (0 = off).
 *
 * --control-fd N ties armsim's life to whoever holds the other end of that
 * pipe: when the last writer closes it (the console exits, or is SIGKILLed and
 * the kernel closes its files) armsim ends as if it got SIGTERM. This is how
 * console/link/virtual.py starts it, so a killed console never leaves an
 * orphaned arm behind. A pipe, not prctl(PR_SET_PDEATHSIG): the death signal
 * follows the thread that forked, and the console starts armsim from a worker
 * thread (asyncio.to_thread) that may end long before the console does; and a
 * parent that died before armsim got going is seen too (the pipe is already
 * closed: POLLHUP at once).
 *
 * --eeprom FILE keeps the board's data EEPROM (the pulse limits) in FILE
 * (sim_eeprom.c). --miscalibrate SEED / --servos FILE give the servos their
 * own centre, gain and direction, and --angles PATH reports where each horn
 * physically is (servo_model.c). On a pty the client's termios speed must be
 * --baud (baud_guard.c). --ssc32-only plays a stock SSC-32 (below).
 *
 * With no client on the slave, Linux fails master reads with EIO and poll
 * reports POLLHUP forever: armsim then retries once per frame and drops its
 * replies, so a client may close and reopen the port at any time.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "../src/core/core.h"
#include "armsim.h"

#define QUEUE_SIZE 8192u /* power of two */
#define NS_PER_S 1000000000LL
#define FRAME_NS ((int64_t)CORE_FRAME_US * 1000LL)

struct byte_queue {
    uint8_t data[QUEUE_SIZE];
    int64_t ready[QUEUE_SIZE]; /* time the byte has fully crossed the wire */
    unsigned head, tail;       /* free-running; count = tail - head */
    int64_t last_ready;
};

static struct byte_queue rxq, txq;
static int64_t byte_ns; /* 0 = unpaced */
static int64_t sim_now; /* time of the event being processed */
static unsigned long tx_dropped;
static unsigned long rx_wrong_baud;
static volatile sig_atomic_t stop_requested;
static int ssc32_only;

/* --ssc32-only: a stock Lynxmotion SSC-32 speaks no binary protocol, so the
 * bytes only a binary frame has (0x80 and above, control characters other
 * than CR, LF, ESC and tab) never reach the core (it would start a frame at
 * 0xA5), and VER answers an SSC-32 version line instead of ARMFW. The
 * SSC-32 subset itself is the firmware's, unchanged. */
#define SSC32_VERSION "SSC32-V2.50USB\r"
static const char armfw_prefix[] = "ARMFW ";
static uint8_t held[64];  /* reply bytes that may be the start of an ARMFW line */
static unsigned held_len;

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * NS_PER_S + ts.tv_nsec;
}

static unsigned queue_count(const struct byte_queue *q) { return q->tail - q->head; }

/* Append a byte that starts its trip at time t; returns 0 when full. */
static int queue_push(struct byte_queue *q, uint8_t b, int64_t t)
{
    int64_t start;
    if (queue_count(q) >= QUEUE_SIZE)
        return 0;
    start = q->last_ready > t ? q->last_ready : t;
    q->last_ready = start + byte_ns;
    q->data[q->tail % QUEUE_SIZE] = b;
    q->ready[q->tail % QUEUE_SIZE] = q->last_ready;
    q->tail++;
    return 1;
}

/* The reply bytes one event queued (from tx_start on) leave together, when
 * the last of them has crossed the wire. A UART sends a frame's bytes back to
 * back; armsim writing each byte at its own time could be descheduled between
 * two of them on a loaded machine, and the client would see a frame with a
 * hole in it, which a real board never sends. The client still has the whole
 * frame exactly when a real wire would have completed it. */
static void leave_together(unsigned tx_start)
{
    unsigned i;
    int64_t last;
    if (txq.tail - tx_start < 2)
        return;
    last = txq.ready[(txq.tail - 1) % QUEUE_SIZE];
    for (i = tx_start; i != txq.tail; i++)
        txq.ready[i % QUEUE_SIZE] = last;
}

static void tx_push(uint8_t b)
{
    if (!queue_push(&txq, b, sim_now))
        tx_dropped++;
}

static void tx_flush_held(void)
{
    unsigned i;
    for (i = 0; i < held_len; i++)
        tx_push(held[i]);
    held_len = 0;
}

void hal_tx_byte(uint8_t b)
{
    const char *v;
    if (!ssc32_only) {
        tx_push(b);
        return;
    }
    if (held_len < sizeof armfw_prefix - 1 && b != (uint8_t)armfw_prefix[held_len]) {
        tx_flush_held(); /* not a version line after all */
        if (b == (uint8_t)armfw_prefix[0])
            held[held_len++] = b;
        else
            tx_push(b);
        return;
    }
    if (b == '\r') { /* the end of "ARMFW x.y.z+rev": say what a stock board says */
        held_len = 0;
        for (v = SSC32_VERSION; *v; v++)
            tx_push((uint8_t)*v);
        return;
    }
    if (held_len < sizeof held)
        held[held_len++] = b;
}

static int ssc32_byte(uint8_t b)
{
    return (b >= 0x20 && b < 0x7F) || b == '\r' || b == '\n' || b == 0x1B || b == '\t';
}

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

static void usage(void)
{
    fprintf(stderr, "usage: armsim [--link PATH] [--baud N] [--debug] [--fd N] [--control-fd N]\n"
                    "              [--eeprom FILE] [--miscalibrate SEED | --servos FILE] [--angles PATH] [--ssc32-only]\n"
                    "  --link PATH       also make PATH a symlink to the pty slave\n"
                    "  --baud N          pace the wire at N/10 bytes/s (default 115200, 0 = unpaced)\n"
                    "  --debug           print changed pulses per frame on stderr\n"
                    "  --fd N            use the open file descriptor N instead of a new pty\n"
                    "  --control-fd N    exit when the pipe on fd N is closed by its writer\n"
                    "  --eeprom FILE     keep the board's data EEPROM (pulse limits) in FILE across runs\n"
                    "  --miscalibrate SEED  servos with their own centre, gain and direction (seeded)\n"
                    "  --servos FILE     the same from FILE: '<ch> <offset us> <us per deg> <1|-1>' per line\n"
                    "  --angles PATH     keep 'frame=<n> pulses=... deg=...' (the horns' angles) in PATH\n"
                    "  --ssc32-only      answer like a stock SSC-32: no binary protocol, SSC-32 VER\n");
}

static int parse_uint(const char *s, long max, long *out)
{
    char *end;
    long v;
    errno = 0;
    v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < 0 || v > max)
        return 0;
    *out = v;
    return 1;
}

static int open_pty(char *path, size_t size)
{
    int fd = posix_openpt(O_RDWR | O_NOCTTY);
    const char *name;
    if (fd < 0 || grantpt(fd) || unlockpt(fd) || !(name = ptsname(fd))) {
        perror("armsim: cannot open a pseudo-terminal");
        return -1;
    }
    snprintf(path, size, "%s", name);
    return fd;
}

static void make_raw(int fd)
{
    struct termios t;
    if (tcgetattr(fd, &t) == 0) { /* on a pty master this is the slave's termios */
        cfmakeraw(&t);
        tcsetattr(fd, TCSANOW, &t);
    }
}

static int make_link(const char *link, const char *target)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", link, (long)getpid());
    unlink(tmp);
    if (symlink(target, tmp) || rename(tmp, link)) {
        fprintf(stderr, "armsim: cannot create the link %s: %s\n", link, strerror(errno));
        unlink(tmp);
        return 0;
    }
    return 1;
}

static void remove_link(const char *link, const char *target)
{
    char buf[4096];
    ssize_t n = readlink(link, buf, sizeof buf - 1);
    if (n > 0) {
        buf[n] = 0;
        if (strcmp(buf, target) == 0)
            unlink(link);
    }
}

/* Drain the control pipe; 1 once its writer has closed it (EOF or an error). */
static int control_closed(int cfd)
{
    char buf[64];
    ssize_t n;
    while ((n = read(cfd, buf, sizeof buf)) > 0)
        ;
    return n == 0 || (errno != EAGAIN && errno != EINTR);
}

/* The physical horn angles, rewritten whenever an output changed (and once at start). */
static void report_angles(const char *path, unsigned long frame)
{
    static uint16_t last[CORE_NUM_CHANNELS], resting[CORE_NUM_CHANNELS];
    static int started;
    uint16_t p[CORE_NUM_CHANNELS];
    uint8_t ch;
    int changed = !started;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        p[ch] = core_pulse_us(ch);
        if (!started)
            resting[ch] = 1500; /* where the horn is before the first pulse: unknown, say centre */
        if (p[ch] != last[ch])
            changed = 1;
        if (p[ch] != 0)
            resting[ch] = p[ch];
        last[ch] = p[ch];
    }
    started = 1;
    if (changed)
        servo_model_report(path, frame, p, resting);
}

static void debug_frame(unsigned long frame)
{
    static uint16_t last[CORE_NUM_CHANNELS];
    uint16_t p[CORE_NUM_CHANNELS];
    uint8_t ch;
    int changed = 0;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        p[ch] = core_pulse_us(ch);
        if (p[ch] != last[ch])
            changed = 1;
        last[ch] = p[ch];
    }
    if (changed)
        fprintf(stderr, "frame=%lu pulses=%u,%u,%u,%u,%u,%u\n", frame, p[0], p[1], p[2], p[3], p[4], p[5]);
}

int main(int argc, char **argv)
{
    const char *link = NULL, *eeprom_path = NULL, *servo_file = NULL, *angles_path = NULL;
    long seed = -1;
    long baud = 115200, given_fd = -1, control_fd = -1, v;
    int debug = 0, fd, i, hup = 0, own_pty = 0;
    char path[4096];
    int64_t next_tick, retry_at = 0, now, wake;
    unsigned long frame = 0;
    sigset_t block, orig;
    struct sigaction sa;

    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--link") && i + 1 < argc)
            link = argv[++i];
        else if (!strcmp(argv[i], "--baud") && i + 1 < argc && parse_uint(argv[i + 1], 10000000L, &v))
            baud = v, i++;
        else if (!strcmp(argv[i], "--fd") && i + 1 < argc && parse_uint(argv[i + 1], 1000000L, &v))
            given_fd = v, i++;
        else if (!strcmp(argv[i], "--control-fd") && i + 1 < argc && parse_uint(argv[i + 1], 1000000L, &v))
            control_fd = v, i++;
        else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc)
            eeprom_path = argv[++i];
        else if (!strcmp(argv[i], "--miscalibrate") && i + 1 < argc && parse_uint(argv[i + 1], 0xFFFFFFFFL, &v))
            seed = v, i++;
        else if (!strcmp(argv[i], "--servos") && i + 1 < argc)
            servo_file = argv[++i];
        else if (!strcmp(argv[i], "--angles") && i + 1 < argc)
            angles_path = argv[++i];
        else if (!strcmp(argv[i], "--ssc32-only"))
            ssc32_only = 1;
        else if (!strcmp(argv[i], "--debug"))
            debug = 1;
        else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage();
            return 0;
        } else {
            fprintf(stderr, "armsim: bad argument '%s'\n", argv[i]);
            usage();
            return 2;
        }
    }
    byte_ns = baud ? (10LL * NS_PER_S + baud / 2) / baud : 0;
    if (seed >= 0 && servo_file) {
        fprintf(stderr, "armsim: --miscalibrate and --servos exclude each other\n");
        return 2;
    }
    servo_model_defaults();
    if (seed >= 0)
        servo_model_miscalibrate((uint32_t)seed);
    if (servo_file && !servo_model_load(servo_file))
        return 2;
    if (debug && (seed >= 0 || servo_file))
        servo_model_describe(stderr);
    if (!sim_eeprom_open(eeprom_path))
        return 2;

    if (given_fd >= 0) {
        fd = (int)given_fd;
        if (fcntl(fd, F_GETFD) < 0) {
            fprintf(stderr, "armsim: --fd %ld is not an open file descriptor\n", given_fd);
            return 2;
        }
        if (isatty(fd) && ttyname(fd))
            snprintf(path, sizeof path, "%s", ttyname(fd));
        else
            snprintf(path, sizeof path, "fd:%d", fd);
    } else {
        fd = open_pty(path, sizeof path);
        if (fd < 0)
            return 1;
        own_pty = 1;
    }
    if (control_fd >= 0) {
        if (fcntl((int)control_fd, F_GETFD) < 0) {
            fprintf(stderr, "armsim: --control-fd %ld is not an open file descriptor\n", control_fd);
            return 2;
        }
        fcntl((int)control_fd, F_SETFL, fcntl((int)control_fd, F_GETFL) | O_NONBLOCK);
    }
    if (isatty(fd)) {
        make_raw(fd);
        baud_guard_init(fd, baud);
    }
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    if (link && own_pty && !make_link(link, path))
        return 1;

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    sigemptyset(&block);
    sigaddset(&block, SIGTERM);
    sigaddset(&block, SIGINT);
    sigaddset(&block, SIGHUP);
    sigprocmask(SIG_BLOCK, &block, &orig);

    printf("%s\n", path);
    fflush(stdout);

    core_init();
    if (angles_path)
        report_angles(angles_path, 0);
    next_tick = now_ns() + FRAME_NS;

    while (!stop_requested) {
        struct pollfd pfds[2];
        struct pollfd *pfd = &pfds[0];
        struct timespec ts;

        now = now_ns();
        /* read what the client sent */
        if (!hup || now >= retry_at) {
            uint8_t buf[512];
            unsigned room = QUEUE_SIZE - queue_count(&rxq);
            ssize_t n = read(fd, buf, room < sizeof buf ? room : sizeof buf);
            if (n > 0 && !baud_guard_matches(fd)) {
                hup = 0;
                rx_wrong_baud += (unsigned long)n; /* framing errors: nothing reaches the firmware */
            } else if (n > 0) {
                ssize_t k;
                hup = 0;
                for (k = 0; k < n; k++)
                    if (!ssc32_only || ssc32_byte(buf[k]))
                        queue_push(&rxq, buf[k], now);
            } else if (n == 0 && !own_pty && !isatty(fd)) {
                break; /* EOF on a pipe or socket: nobody will ever talk again */
            } else if (n < 0 && errno == EIO) {
                hup = 1;
                retry_at = now + FRAME_NS;
            } else if (n < 0 && errno == EAGAIN) {
                hup = 0;
            }
        }

        /* run every event that is due, oldest first */
        for (;;) {
            int have_rx = queue_count(&rxq) > 0;
            int64_t t_rx = have_rx ? rxq.ready[rxq.head % QUEUE_SIZE] : INT64_MAX;
            if (t_rx <= next_tick && t_rx <= now) {
                unsigned tx_start = txq.tail;
                sim_now = t_rx;
                core_rx_byte(rxq.data[rxq.head % QUEUE_SIZE]);
                leave_together(tx_start);
                rxq.head++;
            } else if (next_tick <= now) {
                unsigned tx_start = txq.tail;
                sim_now = next_tick;
                core_frame_tick();
                leave_together(tx_start);
                frame++;
                if (debug)
                    debug_frame(frame);
                if (angles_path)
                    report_angles(angles_path, frame);
                next_tick += FRAME_NS;
                if (now - next_tick > 50 * FRAME_NS) /* stalled for > 1 s: resync */
                    next_tick = now + FRAME_NS;
            } else
                break;
        }

        /* send the replies whose time has come */
        if (hup) {
            txq.head = txq.tail;
        } else {
            uint8_t out[512];
            unsigned n = 0;
            while (n < sizeof out && queue_count(&txq) - n > 0 && txq.ready[(txq.head + n) % QUEUE_SIZE] <= now) {
                out[n] = txq.data[(txq.head + n) % QUEUE_SIZE];
                n++;
            }
            if (n > 0 && !baud_guard_matches(fd))
                memset(out, 0, n); /* read at the wrong rate: garbage */
            if (n > 0) {
                ssize_t w = write(fd, out, n);
                if (w > 0)
                    txq.head += (unsigned)w;
                else if (w < 0 && errno == EIO)
                    txq.head = txq.tail;
            }
        }

        /* sleep until the next event */
        wake = next_tick;
        if (queue_count(&rxq) && rxq.ready[rxq.head % QUEUE_SIZE] < wake)
            wake = rxq.ready[rxq.head % QUEUE_SIZE];
        if (queue_count(&txq) && txq.ready[txq.head % QUEUE_SIZE] < wake)
            wake = txq.ready[txq.head % QUEUE_SIZE];
        if (hup && retry_at < wake)
            wake = retry_at;
        pfd->fd = fd;
        pfd->events = 0;
        pfd->revents = 0;
        if (!hup && queue_count(&rxq) < QUEUE_SIZE)
            pfd->events |= POLLIN;
        if (!hup && queue_count(&txq) && txq.ready[txq.head % QUEUE_SIZE] <= now)
            pfd->events |= POLLOUT; /* the client is slow to read: wait for room */
        if (!pfd->events)
            pfd->fd = -1; /* nothing to wait for on the port (poll skips it) */
        pfds[1].fd = (int)control_fd; /* -1 without --control-fd: skipped */
        pfds[1].events = POLLIN;
        pfds[1].revents = 0;
        now = now_ns();
        if (wake < now)
            wake = now;
        ts.tv_sec = (time_t)((wake - now) / NS_PER_S);
        ts.tv_nsec = (long)((wake - now) % NS_PER_S);
        if (ppoll(pfds, 2, &ts, &orig) > 0) {
            if ((pfd->revents & POLLHUP) && !(pfd->revents & POLLIN)) {
                hup = 1;
                retry_at = now_ns() + FRAME_NS;
            }
            if (pfds[1].revents && control_closed((int)control_fd))
                stop_requested = 1;
        }
    }

    if (link && own_pty)
        remove_link(link, path);
    if (debug && tx_dropped)
        fprintf(stderr, "armsim: %lu reply bytes dropped (client not reading)\n", tx_dropped);
    if (debug && rx_wrong_baud)
        fprintf(stderr, "armsim: %lu bytes discarded: the client's speed is not %ld baud\n", rx_wrong_baud, baud);
    return 0;
}
