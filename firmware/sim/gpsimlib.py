"""Drive gpsim headless for the PIC18F452 firmware and read back what it did.

A Scenario is a timeline: wait / send steps become a gpsim command script
(break at absolute cycles, one `U1.tx = <byte>` per byte, queued by the
usart module and sent back to back at line rate).  gpsim logs every write to
LATB (servo edges) and TXREG (reply bytes) with its cycle; the checks work
on those two lists.  Python 3 stdlib only.

Time base: 40 MHz Fosc, 10 MHz instruction clock, so 1 cycle = 0.1 us and
1 ms = 10000 cycles.
"""
import os
import re
import subprocess

CYCLES_PER_US = 10
CYCLES_PER_MS = 10000
FRAME_CYCLES = 200000


def crc16_ccitt_false(data, crc=0xFFFF):
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def frame(seq, typ, payload=b""):
    """Binary frame host->board: A5 LEN SEQ TYPE PAYLOAD CRC_LO CRC_HI."""
    body = bytes([len(payload), seq & 0xFF, typ]) + bytes(payload)
    crc = crc16_ccitt_false(body)
    return b"\xa5" + body + bytes([crc & 0xFF, crc >> 8])


def u16(*vals):
    out = b""
    for v in vals:
        out += bytes([v & 0xFF, (v >> 8) & 0xFF])
    return out


def parse_frames(data):
    """Split board->host bytes into (frames, other_bytes); frames are
    (seq, type, payload, crc_ok)."""
    frames, other, i = [], bytearray(), 0
    while i < len(data):
        if data[i] == 0xA5 and i + 1 < len(data):
            n = data[i + 1]
            if i + 6 + n <= len(data):
                body = data[i + 1:i + 4 + n]
                crc = data[i + 4 + n] | (data[i + 5 + n] << 8)
                frames.append((body[1], body[2], bytes(body[3:]), crc == crc16_ccitt_false(body)))
                i += 6 + n
                continue
        other.append(data[i])
        i += 1
    return frames, bytes(other)


class Result:
    def __init__(self, latb, tx, other=None):
        self.latb = latb        # [(cycle, value)] every LATB write
        self.tx = tx            # [(cycle, byte)] every TXREG write
        self.other = other or {}  # {"_name": [(cycle, value)]} for Scenario.watch

    def tx_between(self, c0, c1=None):
        return bytes(b for c, b in self.tx if c >= c0 and (c1 is None or c < c1))

    def pulses(self, c0, c1):
        """{ch: [(rise_cycle, width_cycles)]} for pulses that rise and fall in [c0, c1)."""
        out = {ch: [] for ch in range(6)}
        prev = None
        rise = {}
        for c, v in self.latb:
            if prev is not None:
                for ch in range(6):
                    bit = 1 << ch
                    if not prev & bit and v & bit:
                        rise[ch] = c
                    elif prev & bit and not v & bit and ch in rise:
                        if rise[ch] >= c0 and c < c1:
                            out[ch].append((rise[ch], c - rise[ch]))
                        del rise[ch]
            prev = v
        return out

    def frame_starts(self, c0, c1):
        """cycles of LATB writes that raise at least one output, in [c0, c1)."""
        out, prev = [], 0
        for c, v in self.latb:
            if v & ~prev & 0x3F and c0 <= c < c1:
                out.append(c)
            prev = v
        return out

    def widths_per_frame(self, c0, c1):
        """[(rise_cycle, [width_us or None] * 6)] per frame in [c0, c1)."""
        p = self.pulses(c0, c1)
        starts = self.frame_starts(c0, c1)
        rows = []
        for s in starts:
            if s + 30000 > c1:          # pulses may still be running at c1
                continue
            row = []
            for ch in range(6):
                w = [wid for r, wid in p[ch] if r == s]
                row.append(w[0] / CYCLES_PER_US if w else None)
            rows.append((s, row))
        return rows


def read_eeprom_hex(path, size=256):
    """The data EEPROM image in an Intel HEX file written by gpsim's `dump e` (address 0 = first cell)."""
    data = bytearray(b"\xff" * size)
    for line in open(path):
        line = line.strip()
        if not line.startswith(":"):
            continue
        n, addr, typ = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        if typ == 0:
            data[addr:addr + n] = bytes.fromhex(line[9:9 + 2 * n])
    return bytes(data[:size])


def write_eeprom_hex(path, data):
    """An Intel HEX file gpsim's `load e` reads: the image in 32-byte records."""
    lines = []
    for at in range(0, len(data), 32):
        chunk = bytes(data[at:at + 32])
        rec = bytes([len(chunk), at >> 8, at & 0xFF, 0]) + chunk
        lines.append(":%s%02X" % (rec.hex().upper(), (-sum(rec)) & 0xFF))
    lines.append(":00000001FF")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


class Scenario:
    def __init__(self, name, cod, workdir, baud=115200, gpsim="gpsim", watch=()):
        self.name, self.cod, self.workdir, self.baud, self.gpsim = name, cod, workdir, baud, gpsim
        self.watch = list(watch)    # extra RAM symbols whose writes are logged
        # The data EEPROM: loaded from this HEX file before reset (a "power cycle" carries the image
        # over), dumped to that one at the end. gpsim's own EEPROM starts as 0x00 bytes, not 0xFF.
        self.eeprom_in = None
        self.eeprom_out = None
        self.now = 0            # cycles
        self.busy_until = 0     # when the last queued byte has been received
        self.cmds = []
        self.marks = {}

    def mark(self, label):
        self.marks[label] = self.now
        return self.now

    def wait_ms(self, ms):
        return self.until(self.now + int(ms * CYCLES_PER_MS))

    def until(self, cycle):
        if cycle > self.now:
            self.cmds.append("break c %d" % cycle)
            self.cmds.append("run")
            self.now = cycle
        return self.now

    def byte_cycles(self):
        # gpsim 0.31's usart module sends back-to-back bytes 11 bit times apart
        # (measured: 11450 cycles per byte at 9600), one more than 8N1 needs
        return 11 * 10000000 // self.baud

    def send(self, data, label=None):
        """Queue bytes now (they follow any still queued, back to back at line
        rate); returns (first_cycle, cycle when the last byte has arrived)."""
        if isinstance(data, str):
            data = data.encode("ascii")
        start = max(self.now, self.busy_until)
        if label:
            self.marks[label] = start
        for b in data:
            self.cmds.append("U1.tx = %d" % b)
        self.busy_until = start + len(data) * self.byte_cycles()
        return start, self.busy_until

    def after(self, ms, reply_bytes=0):
        """Wait until the sent bytes are in, plus ms, plus the time the board
        needs to send reply_bytes at this baud rate."""
        return self.until(max(self.now, self.busy_until) + int(ms * CYCLES_PER_MS)
                          + reply_bytes * self.byte_cycles())

    def run(self):
        os.makedirs(self.workdir, exist_ok=True)
        log = os.path.abspath(os.path.join(self.workdir, self.name + ".log"))
        stc = os.path.join(self.workdir, self.name + ".stc")
        lines = [
            "processor pic18f452",
            "load %s" % os.path.abspath(self.cod),
            "frequency 40000000",
        ]
        if self.eeprom_in:
            lines.append('load e p18f452 "%s"' % os.path.abspath(self.eeprom_in))
        lines += [
            "module library libgpsim_modules",
            "module load usart U1",
            "node nrx", "node ntx",
            "attach nrx portc7 U1.TXPIN",
            "attach ntx portc6 U1.RXPIN",
            "U1.txbaud = %d" % self.baud,
            "U1.rxbaud = %d" % self.baud,
            "log on %s" % log,
            "log w _LATB",
            "log w _TXREG",
        ]
        addrs = symbol_addresses(os.path.join(os.path.dirname(os.path.abspath(self.cod)), "armfw.map"))
        watch = {}
        for w in self.watch:
            if w in addrs:
                watch["%03X" % addrs[w]] = w
                lines.append("log w 0x%x" % addrs[w])
        lines += self.cmds
        if self.eeprom_out:
            lines.append('dump e p18f452 "%s"' % os.path.abspath(self.eeprom_out))
        lines.append("quit")
        with open(stc, "w") as f:
            f.write("\n".join(lines) + "\n")
        if os.path.exists(log):
            os.remove(log)
        out = subprocess.run(["nice", self.gpsim, "-i", "-S", "disable", "-c", stc],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             timeout=600)
        with open(os.path.join(self.workdir, self.name + ".out"), "wb") as f:
            f.write(out.stdout)
        return parse_log(log, self.now, watch)


_CYC = re.compile(r"0x([0-9A-Fa-f]{16}) p18f")
_WR = re.compile(r"Wrote: 0x([0-9A-Fa-f]+) to (\S+)\(0x0([0-9A-Fa-f]{3})\)")


def symbol_addresses(mapfile):
    """{symbol: address} of the data symbols in a gplink map (statics too)."""
    out = {}
    pat = re.compile(r"^\s*(\S+)\s+0x([0-9a-fA-F]+)\s+data\s")
    if os.path.exists(mapfile):
        for line in open(mapfile):
            m = pat.match(line)
            if m:
                out[m.group(1)] = int(m.group(2), 16)
    return out


def parse_log(path, end_cycle, watch=None):
    latb, tx, other, cyc = [], [], {}, None
    if not os.path.exists(path):
        raise RuntimeError("gpsim wrote no log %s" % path)
    with open(path, errors="replace") as f:
        for line in f:
            m = _CYC.search(line)
            if m:
                cyc = int(m.group(1), 16)
                continue
            m = _WR.search(line)
            if m and cyc is not None and cyc < end_cycle:
                v = int(m.group(1), 16) & 0xFF
                addr = m.group(3).upper()
                if addr == "F8A":
                    latb.append((cyc, v))
                elif addr == "FAD":
                    tx.append((cyc, v))
                elif watch and addr in watch:
                    other.setdefault(watch[addr], []).append((cyc, v))
    return Result(latb, tx, other)
