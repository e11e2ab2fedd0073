"""The doctor's checks in the order a user fixes them, each bounded in time, as one list of findings.

The order follows the path of a command: the port, the board behind it (baud, protocol, firmware), whether
frames can be scheduled on time, the microphone, the recognizer, then the two files. The config is read
first, quietly, because the others need its port, baud, board and device; its finding is reported in its place
near the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from console.config import Config
from console.doctor import board as board_checks
from console.doctor import files, port as port_checks, timing, voice
from console.doctor.findings import Finding, bounded, failed, info, skipped

PORT_TIMEOUT_S = 5.0
BOARD_TIMEOUT_S = 10.0  # three rates, VER and STATUS each, with margin for a loaded machine
MIC_TIMEOUT_S = 15.0  # the first block may take MicrophoneSource.FIRST_BLOCK_S (PulseAudio, Bluetooth)
RECOGNIZER_TIMEOUT_S = 120.0  # a large vosk model takes seconds to load
FILE_TIMEOUT_S = 10.0
TIMING_TIMEOUT_S = 30.0  # one throwaway process


@dataclass(frozen=True)
class DoctorOptions:
    config: str | None = None  # --config
    port: str | None = None  # --port, else [link] port
    listen_s: float = voice.LISTEN_S


def run_doctor(options: DoctorOptions, on_finding: Callable[[Finding], None] | None = None) -> list[Finding]:
    """Every check, in order; ``on_finding`` sees each one as soon as it is known (the text report)."""
    findings: list[Finding] = []

    def add(*found: Finding) -> None:
        for finding in found:
            findings.append(finding)
            if on_finding is not None:
                on_finding(finding)

    config, config_finding = files.load(options.config)
    unreadable = not config_finding.ok and config.source is None  # the defaults stand in for the file
    add(*link_findings(config, options.port, config_unreadable=unreadable))
    add(bounded(timing.CHECK, TIMING_TIMEOUT_S, timing.timing_finding,
                on_timeout="the machine is too busy to start a process: try again"))
    portaudio = bounded("PortAudio", MIC_TIMEOUT_S, voice.check_portaudio,
                        on_timeout="PortAudio hangs at start-up: check the sound server (PulseAudio, PipeWire)")
    add(portaudio)
    mic = bounded("microphone", MIC_TIMEOUT_S,
                  lambda: voice.microphone_findings(config.voice.device or None, portaudio.ok, options.listen_s),
                  on_timeout="the input device hangs: unplug and replug it, or pick another [voice] device")
    add(*(mic if isinstance(mic, list) else [mic]))
    add(bounded("recognizer", RECOGNIZER_TIMEOUT_S, lambda: voice.check_recognizer(config.voice),
                on_timeout="the model takes too long to load: check [voice] model"))
    add(config_finding)
    add(bounded("pose file", FILE_TIMEOUT_S, lambda: files.pose_finding(config),
                on_timeout="the pose file's disk does not answer: check [poses] file"))
    return findings


def link_findings(config: Config, port: str | None, *, config_unreadable: bool = False) -> list[Finding]:
    """Port, board, protocol, firmware; one info line when no port is configured (the simulated arm)."""
    url = port or config.link.port
    if not url:
        return [sim_finding(config_unreadable)]
    checked = bounded("serial port", PORT_TIMEOUT_S, lambda: port_checks.check_port(url, config.link.baud),
                      on_timeout="the port does not open: unplug and replug the adapter")
    names = ("board answers VER", "protocol", "firmware version")
    if not checked.ok:
        return [checked] + [skipped(name, "the serial port failed") for name in names]
    found = bounded("board answers VER", BOARD_TIMEOUT_S,
                    lambda: board_checks.find_board(url, config.link.baud),
                    on_timeout="the port stopped answering: unplug and replug the adapter")
    if isinstance(found, Finding):
        return [checked, found] + [skipped(name, "the board check failed") for name in names[1:]]
    board, probes = found
    return [checked,
            board_checks.answer_finding(board, probes, config.link.baud),
            board_checks.protocol_finding(board, config.link.board),
            board_checks.firmware_finding(board)]


def sim_finding(config_unreadable: bool = False) -> Finding:
    from console.link.virtual import armsim_path

    check = "serial port"
    if config_unreadable:
        return skipped(check, "the config cannot be read, so its [link] port is unknown (or pass --port)")
    path = armsim_path()
    if not path.exists():
        return failed(check, f"no port configured, so the console would run the simulated arm, but {path} "
                      "is missing", "build it: make -C firmware virtual (or set [link] port / pass --port)")
    return info(check, "no port configured; the console would run the simulated arm",
                "set [link] port in the config (or pass --port) to check a real board")
