"""Who is on the other end of the port: does it answer ``VER``, at which baud, in which protocol, which version.

Only questions go out: ``VER`` (both boards answer it) and, for this firmware, one binary STATUS_REQ. Neither
moves a servo or changes a setting (PROTOCOL.md), so the doctor is safe to run with the arm powered.

Wrong baud is the classic first-day mistake (a board flashed with ``armfw-9600.hex``, a config left at
115200): a UART at the wrong rate sees framing errors, so the board answers nothing, or garbage. Trying the
other release rates turns "no answer" into "your board is at 9600: set [link] baud = 9600".
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import serial

from console.doctor.findings import Finding, failed, info, passed, skipped
from console.link import protocol

#: The rates the firmware release is built for (``make -C firmware release``), the configured one first.
RELEASE_BAUDS = (115200, 38400, 9600)

#: The firmware version this console is written for: same major, at least this minor (PROTOCOL.md, Versions:
#: a minor adds what an older host can ignore, so a newer minor is fine; 1.2 brought the EEPROM limits that
#: calibration stores).
EXPECTED_FIRMWARE = (1, 2, 0)

ARMFW = re.compile(r"ARMFW (\d+)\.(\d+)\.(\d+)(?:\+(\S+))?")
ESC_VER = b"\x1bVER\r"  # ESC first: a board holding half a line from before throws it away


@dataclass(frozen=True)
class Probe:
    """One ``VER`` at one baud: the reply line (None: none), and how many other bytes came (garbage)."""

    baud: int
    reply: str | None
    noise: int = 0


@dataclass(frozen=True)
class Board:
    """What answered: at which baud, its ``VER`` line, its kind, and (this firmware) its STATUS."""

    baud: int
    version_line: str
    kind: str  # "armfw" (this firmware), "ssc32" (a stock Lynxmotion SSC-32), "other"
    status: protocol.Status | None = None


def kind_of(line: str) -> str:
    if line.startswith("ARMFW"):
        return "armfw"
    if re.match(r"SSC-?32", line, re.IGNORECASE):
        return "ssc32"
    return "other"


def parse_armfw(line: str) -> tuple[tuple[int, int, int], str | None] | None:
    """``ARMFW 1.2.0+1a2b3c4d`` -> ((1, 2, 0), "1a2b3c4d"); no revision before 1.2; None when not ARMFW."""
    match = ARMFW.fullmatch(line.strip())
    if match is None:
        return None
    major, minor, patch, revision = match.groups()
    return (int(major), int(minor), int(patch)), revision


def open_port(port: str, baud: int) -> serial.SerialBase:
    return serial.serial_for_url(port, baudrate=baud, timeout=0.05, write_timeout=1.0, exclusive=True)


def ask_version(port: str, baud: int, timeout_s: float) -> Probe:
    """Open at ``baud``, send ``VER``, read one line until CR or ``timeout_s``."""
    with open_port(port, baud) as link:
        link.reset_input_buffer()
        link.write(ESC_VER)
        data = bytearray()
        deadline = time.monotonic() + timeout_s
        while b"\r" not in data and time.monotonic() < deadline:
            data += link.read(link.in_waiting or 1)
    line, _, _ = bytes(data).partition(b"\r")
    text = line.replace(b"\x00", b"").strip()
    if text and all(32 <= b < 127 for b in text):
        return Probe(baud, text.decode("ascii"))
    return Probe(baud, None, len(data))


def ask_status(port: str, baud: int, timeout_s: float) -> protocol.Status | None:
    """One binary STATUS_REQ; the STATUS frame that answers it, or None."""
    decoder = protocol.FrameDecoder()
    with open_port(port, baud) as link:
        link.reset_input_buffer()
        link.write(protocol.encode(protocol.StatusRequest(), seq=1))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for frame in decoder.feed(link.read(link.in_waiting or 1)):
                if isinstance(frame.message, protocol.Status):
                    return frame.message
    return None


def bauds_to_try(configured: int) -> list[int]:
    return [configured] + [b for b in RELEASE_BAUDS if b != configured]


def find_board(port: str, configured: int, timeout_s: float = 1.0) -> tuple[Board | None, list[Probe]]:
    """``VER`` at the configured baud, then at the other release rates until something answers."""
    probes: list[Probe] = []
    for baud in bauds_to_try(configured):
        probe = ask_version(port, baud, timeout_s)
        probes.append(probe)
        if probe.reply is not None:
            kind = kind_of(probe.reply)
            status = ask_status(port, baud, timeout_s) if kind == "armfw" else None
            return Board(baud, probe.reply, kind, status), probes
    return None, probes


# ------------------------------------------------------------------------------------------- the findings


def answer_finding(board: Board | None, probes: list[Probe], configured: int) -> Finding:
    check = "board answers VER"
    if board is None:
        tried = ", ".join(str(p.baud) for p in probes)
        garbage = sum(p.noise for p in probes)
        heard = f" (only {garbage} unreadable bytes came back)" if garbage else ""
        return failed(check, f"no answer to VER at {tried} baud{heard}",
                      "check that the board is powered (logic supply, not only the servos), the TX/RX wires "
                      "(crossed: PC TX to board RX) and the cable; see docs/hardware.md")
    if board.baud != configured:
        return failed(check, f"no answer at {configured} baud; your board is at {board.baud} baud "
                      f"(it answered {board.version_line!r})", f"set [link] baud = {board.baud} in the config")
    return passed(check, f"{board.version_line!r} at {board.baud} baud")


def protocol_finding(board: Board | None, configured_board: str) -> Finding:
    check = "protocol"
    if board is None:
        return skipped(check, "the board did not answer")
    if board.kind == "ssc32":
        if configured_board == "ssc32":
            return passed(check, "a stock SSC-32 board, as [link] board = \"ssc32\" says")
        return failed(check, "a stock SSC-32 board, but the console is set to the project's binary protocol",
                      "set [link] board = \"ssc32\" in the config (or flash the project's firmware: "
                      "firmware/FLASHING.md)")
    if board.kind == "other":
        return failed(check, f"the board answered VER with {board.version_line!r}: neither an SSC-32 nor this "
                      "project's firmware", "check the port is the arm's (`armconsole ports`)")
    if board.status is None:
        return failed(check, "this project's firmware answers VER but not a binary STATUS_REQ",
                      "noise on the line or a damaged cable: check the wiring and ground (docs/hardware.md)")
    if configured_board == "ssc32":
        return info(check, "this project's firmware, driven as an SSC-32 ([link] board = \"ssc32\")",
                    "set [link] board = \"binary\" for acknowledged, CRC-checked frames and the watchdog")
    return passed(check, "this project's firmware: binary frames answered (STATUS)")


def firmware_finding(board: Board | None) -> Finding:
    check = "firmware version"
    if board is None:
        return skipped(check, "the board did not answer")
    if board.kind == "ssc32":
        return passed(check, f"stock SSC-32 firmware {board.version_line}: no version needed")
    parsed = parse_armfw(board.version_line) if board.kind == "armfw" else None
    if parsed is None:
        return skipped(check, "not this project's firmware")
    version, revision = parsed
    text = ".".join(map(str, version)) + (f"+{revision}" if revision else "")
    want = ".".join(map(str, EXPECTED_FIRMWARE))
    flash = ("flash the current release (make -C firmware release, then firmware/FLASHING.md: "
             f"armfw-{board.baud}.hex)")
    if version[0] != EXPECTED_FIRMWARE[0]:
        return failed(check, f"firmware {text}, but this console speaks firmware {EXPECTED_FIRMWARE[0]}.x", flash)
    if version < EXPECTED_FIRMWARE:
        return failed(check, f"firmware {text} is older than {want}, which this console expects", flash)
    if board.status is not None and tuple(board.status.version) != version:
        return failed(check, f"VER says {text} but STATUS says {board.status.version_text}",
                      f"the firmware is inconsistent: {flash}")
    newer = " (newer than the console knows: fine, additions are ignored)" if version[:2] > EXPECTED_FIRMWARE[:2] else ""
    return passed(check, f"firmware {text}; the console expects {want} or a later {EXPECTED_FIRMWARE[0]}.x{newer}")
