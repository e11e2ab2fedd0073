/*
 * fuzz_parser.c - libFuzzer target for the core's byte input.
 *
 * The first input byte picks the mode, the rest is the stream:
 *   even: raw bytes, a frame tick after every (mode/2 % 16 + 1) bytes;
 *   odd:  structured: records of [len%49, seq, type, ticks, payload...] turned
 *         into binary frames with a correct CRC (random bytes almost never pass
 *         a CRC, so this is how the fuzzer reaches the message handlers),
 *         optionally followed by raw bytes taken from the record, and
 *         optionally by a power cycle (core_init() keeping the EEPROM image,
 *         so limits a LIMITS_SET stored are loaded back as at a real boot).
 * After every byte and tick the invariants are checked: no output ever leaves
 * its channel's limits (0 = off is allowed), and no output that stays on
 * changes by more than its channel's slew limit (when one is set) from one
 * check to the next. A violation aborts, so libFuzzer reports it like a crash. The core needs no reset between inputs to be
 * correct, but core_init() on a blank EEPROM makes every input reproducible
 * on its own.
 */
#include <stdint.h>
#include <stdlib.h>
#include <stdio.h>

#include "../src/core/core.h"
#include "../src/core/crc16.h"
#include "../src/core/limits.h"
#include "../src/core/eeprom.h"

static unsigned long tx_count;
static uint8_t eeprom[EEPROM_SIZE];

uint8_t hal_eeprom_read(uint8_t addr) { return eeprom[addr]; }
void hal_eeprom_write(uint8_t addr, uint8_t b) { eeprom[addr] = b; }

void hal_tx_byte(uint8_t b)
{
    (void)b;
    tx_count++;
}

static uint16_t last_out[CORE_NUM_CHANNELS];

static void check_limits(void)
{
    uint8_t ch;
    for (ch = 0; ch < CORE_NUM_CHANNELS; ch++) {
        uint16_t pw = core_pulse_us(ch);
        uint16_t was = last_out[ch];
        uint16_t slew = limits_slew(ch);
        if (pw != 0 && (pw < limits_min(ch) || pw > limits_max(ch))) {
            fprintf(stderr, "channel %u output %u us is outside %u..%u\n", ch, pw, limits_min(ch), limits_max(ch));
            abort();
        }
        if (pw != 0 && was != 0 && slew != 0 && (pw > was ? pw - was : was - pw) > slew) {
            fprintf(stderr, "channel %u output %u -> %u us exceeds its slew limit %u\n", ch, was, pw, slew);
            abort();
        }
        last_out[ch] = pw;
    }
    if (core_pulse_us(CORE_NUM_CHANNELS) != 0)
        abort();
}

static void rx(uint8_t b)
{
    core_rx_byte(b);
    check_limits();
}

static void tick(void)
{
    core_frame_tick();
    check_limits();
}

static void send_frame(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint16_t crc = CRC16_INIT;
    uint8_t i;
    crc = crc16_update(crc, len);
    crc = crc16_update(crc, seq);
    crc = crc16_update(crc, type);
    for (i = 0; i < len; i++)
        crc = crc16_update(crc, payload[i]);
    rx(0xA5);
    rx(len);
    rx(seq);
    rx(type);
    for (i = 0; i < len; i++)
        rx(payload[i]);
    rx((uint8_t)crc);
    rx((uint8_t)(crc >> 8));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    size_t i = 1;
    uint8_t mode;
    if (size == 0)
        return 0;
    mode = data[0];
    for (i = 0; i < EEPROM_SIZE; i++)
        eeprom[i] = 0xFF;
    i = 1;
    core_init();
    check_limits(); /* all off: the slew check starts afresh */
    if ((mode & 1) == 0) {
        unsigned every = ((unsigned)(mode >> 1) & 15u) + 1u;
        for (; i < size; i++) {
            rx(data[i]);
            if (i % every == 0)
                tick();
        }
    } else {
        while (i + 4 <= size) {
            uint8_t len = (uint8_t)(data[i] % 49u);
            uint8_t seq = data[i + 1];
            uint8_t type = (uint8_t)(data[i + 2] % 10u); /* 0 (unknown) and every host type 1..9 */
            uint8_t nticks = data[i + 3];
            uint8_t t;
            i += 4;
            if (len > size - i)
                len = (uint8_t)(size - i);
            send_frame(seq, type, data + i, len);
            i += len;
            for (t = 0; t < (nticks & 7u); t++)
                tick();
            if (nticks & 0x80u) { /* a few raw bytes: SSC-32 text or damage */
                uint8_t n = (uint8_t)((nticks >> 3) & 7u);
                while (n-- && i < size)
                    rx(data[i++]);
            }
            if ((nticks & 0x48u) == 0x48u) { /* a power cycle: boot from the EEPROM as it is */
                core_init();
                check_limits();
            }
        }
    }
    tick();
    return 0;
}
