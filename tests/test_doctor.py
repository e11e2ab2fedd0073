"""``armconsole doctor`` against real parts: armsim on a pty (right and wrong baud, SSC-32-only), pyserial, a
second process holding the port, PortAudio (missing, a device that is not there, a PulseAudio null sink),
and broken files. Each test checks the finding a user would read and the fix it names.
"""

from __future__ import annotations

import grp
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from console.arm.poses import PoseStore
from console.doctor import DoctorOptions, Finding, all_ok, run_doctor
from console.doctor import board as board_checks
from console.doctor import port as port_checks
from console.doctor import timing as timing_checks
from tests.helpers import REPO, WITHOUT_PORTAUDIO, as_nobody
from tests.test_priority import realtime_possible

LINK_CHECKS = ("board answers VER", "protocol", "firmware version")


def write_config(tmp_path: Path, *, link: dict | None = None, voice: dict | None = None,
                 poses: Path | None = None) -> Path:
    """A config file with these [link] / [voice] keys and a pose file in the test's folder."""
    lines = ["[poses]", f'file = "{poses or tmp_path / "poses.toml"}"']
    for name, keys in (("link", link), ("voice", voice)):
        if keys:
            lines.append(f"[{name}]")
            lines += [f"{key} = {json.dumps(value)}" for key, value in keys.items()]
    path = tmp_path / "config.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def doctor(config: Path, port: str | None = None) -> dict[str, Finding]:
    findings = run_doctor(DoctorOptions(config=str(config), port=port))
    assert len({f.check for f in findings}) == len(findings), "one finding per check"
    return {f.check: f for f in findings}


def doctor_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "console", *args], capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, **(env or {})}, timeout=300)


# -------------------------------------------------------------------------------------------- the link


def test_no_port_is_an_info_line_about_the_simulated_arm(tmp_path, armsim_binary):
    found = doctor(write_config(tmp_path))
    port = found["serial port"]
    assert port.ok and port.status == "info"
    assert port.detail == "no port configured; the console would run the simulated arm"
    assert not set(LINK_CHECKS) & set(found), "no board to ask: no board findings"


def test_the_all_good_case_against_armsim_exits_0_with_json(tmp_path, sim_arm_factory, pulse_microphone):
    arm = sim_arm_factory(debug=True)
    config = write_config(tmp_path, link={"port": arm.path})
    PoseStore(tmp_path / "poses.toml").save("tray", [0, 45, -90, 0, 0, 30])
    result = doctor_cli("--config", str(config), "doctor", "--json")
    findings = json.loads(result.stdout)
    assert result.returncode == 0, findings
    assert [f["check"] for f in findings] == [
        "serial port", *LINK_CHECKS, "frame timing", "PortAudio", "microphone", "microphone level", "recognizer",
        "config", "pose file"]
    assert all(f["ok"] and set(f) >= {"check", "ok", "detail", "fix"} for f in findings)
    by = {f["check"]: f for f in findings}
    assert "ARMFW 1.2.0+" in by["board answers VER"]["detail"] and "115200" in by["board answers VER"]["detail"]
    assert by["protocol"]["detail"] == "this project's firmware: binary frames answered (STATUS)"
    assert "dBFS" in by["microphone level"]["detail"]
    assert arm.process.poll() is None and arm.debug_lines() == [], "no output ever changed: nothing moved"


def test_frame_timing_says_whether_the_writer_may_run_real_time_and_how_to_allow_it(tmp_path):
    timing = doctor(write_config(tmp_path))["frame timing"]
    assert timing.ok, "never a failure: the arm moves either way"
    if realtime_possible():
        assert timing.status == "ok" and timing.detail.startswith("real-time scheduling permitted")
    else:
        assert timing.status == "info" and "@dialout - rtprio 10" in timing.fix
        assert "/etc/security/limits.d/" in timing.fix


def test_a_user_without_real_time_rights_is_told_the_line_to_add():
    """As "nobody" where the suite runs as root (an operator's login without CAP_SYS_NICE or an rtprio limit)."""

    def finding() -> str:
        found = timing_checks.timing_finding()
        return json.dumps(found.to_json())

    found = json.loads(as_nobody(finding) if os.geteuid() == 0 else finding())
    if os.geteuid() == 0 or not realtime_possible():
        assert found["ok"] and found["status"] == "info", found
        assert found["fix"] == ("add the line `@dialout - rtprio 10` to /etc/security/limits.d/armconsole.conf, "
                                "then log out and in again")
    else:  # a login that was given the rights
        assert found["status"] == "ok", found


def test_a_board_at_9600_is_found_and_named(tmp_path, sim_arm_factory):
    arm = sim_arm_factory(baud=9600)
    config = write_config(tmp_path, link={"port": arm.path, "baud": 115200})
    result = doctor_cli("--config", str(config), "doctor")
    assert result.returncode == 1
    lines = result.stdout.splitlines()
    answer = next(i for i, line in enumerate(lines) if line.startswith("FAIL  board answers VER"))
    assert "your board is at 9600 baud" in lines[answer]
    assert lines[answer + 1].strip() == "fix: set [link] baud = 9600 in the config"
    # what the board is was still found out, at its own rate
    assert any(line.startswith("ok    protocol: this project's firmware") for line in lines)


def test_a_stock_ssc32_board_is_told_apart(tmp_path, sim_arm_factory):
    arm = sim_arm_factory(args=("--ssc32-only",))
    found = doctor(write_config(tmp_path, link={"port": arm.path}))
    assert found["board answers VER"].ok and "SSC32-V2.50USB" in found["board answers VER"].detail
    protocol = found["protocol"]
    assert not protocol.ok and "stock SSC-32" in protocol.detail
    assert protocol.fix.startswith('set [link] board = "ssc32"')
    # set up for it, the same board is fine
    found = doctor(write_config(tmp_path, link={"port": arm.path, "board": "ssc32"}))
    assert found["protocol"].ok and found["firmware version"].ok


HOLDER = """
import sys, time, serial
port = serial.Serial(sys.argv[1], 115200, exclusive=sys.argv[2] == "lock")
print("held", flush=True)
sys.stdin.read()
"""


@pytest.fixture
def hold_port():
    """``hold_port(path, lock)``: another process with the port open (flock'ed like a console, or not)."""
    holders: list[subprocess.Popen[str]] = []

    def hold(path: str, lock: bool) -> subprocess.Popen[str]:
        proc = subprocess.Popen([sys.executable, "-c", HOLDER, path, "lock" if lock else "plain"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        holders.append(proc)
        assert proc.stdout is not None and proc.stdout.readline() == "held\n"
        return proc

    yield hold
    for proc in holders:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("lock", [True, False], ids=["locked like a console", "open without a lock"])
def test_a_port_another_process_holds_is_busy_and_names_it(tmp_path, sim_arm_factory, hold_port, lock):
    arm = sim_arm_factory()
    holder = hold_port(arm.path, lock)
    found = doctor(write_config(tmp_path, link={"port": arm.path}))
    port = found["serial port"]
    assert not port.ok and f"pid {holder.pid} (python" in port.detail
    assert ("busy" if lock else "also open") in port.detail
    assert port.fix.startswith("close that program")
    assert all(found[name].status == "skip" for name in LINK_CHECKS), "nothing is sent to a port another uses"


CONSOLE_HOLDER = """
import sys
from console.link.port_lock import PortLock
lock = PortLock.acquire(sys.argv[1])
print("held", flush=True)
sys.stdin.read()
"""


def test_a_port_another_console_drives_names_that_console(tmp_path, sim_arm_factory):
    """A console's port lock (the one serve and the TUI take) names it: pid and start time."""
    arm = sim_arm_factory()
    holder = subprocess.Popen([sys.executable, "-c", CONSOLE_HOLDER, arm.path], cwd=REPO,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        port = doctor(write_config(tmp_path, link={"port": arm.path}))["serial port"]
        assert not port.ok and f"in use by process {holder.pid} (started at " in port.detail, port.detail
        assert port.fix.startswith("close that console")
    finally:
        holder.kill()
        holder.wait()
    port = doctor(write_config(tmp_path, link={"port": arm.path}))["serial port"]
    assert port.ok, f"the lock of a dead console is not an owner: {port.detail}"


def test_a_port_of_the_dialout_group_names_the_group_to_join():
    try:
        dialout = grp.getgrnam("dialout")
    except KeyError:
        pytest.skip("no dialout group on this machine")
    session, listed = port_checks.in_group("dialout")
    if session:
        pytest.skip("this user is in dialout")
    detail, fix = port_checks.permission_fix("/dev/ttyUSB0", dialout.gr_gid)
    assert "'dialout' group" in detail
    assert fix == ("log out and in again (a new group applies from the next login), or run `newgrp dialout`"
                   if listed else "sudo usermod -aG dialout $USER, then log out and in again")


def test_a_missing_port_says_how_to_find_it(tmp_path):
    found = doctor(write_config(tmp_path, link={"port": str(tmp_path / "ttyUSB9")}))
    assert not found["serial port"].ok and "does not exist" in found["serial port"].detail
    assert "armconsole ports" in found["serial port"].fix


# ------------------------------------------------------------------------------------------- the voice


def test_a_missing_microphone_fails_with_the_config_key_to_set(tmp_path):
    found = doctor(write_config(tmp_path, voice={"device": "no such microphone 4711"}))
    mic = found["microphone"]
    assert not mic.ok and "no input device 'no such microphone 4711'" in mic.detail
    assert "[voice] device" in mic.fix
    assert found["microphone level"].status == "skip"
    assert found["recognizer"].ok


def test_a_microphone_that_delivers_only_silence_fails_the_level_check(tmp_path):
    """A real capture device that delivers digital zeros (ALSA's file plugin reading a file of zeros, the
    way a muted input sounds): it opens, but its level never moves."""
    (tmp_path / "zeros.raw").write_bytes(bytes(2 * 16000 * 10))
    (tmp_path / "alsa").mkdir()
    (tmp_path / "alsa" / "asoundrc").write_text(
        f'pcm.!default {{ type file; slave.pcm "null"; file "/dev/null"; infile "{tmp_path / "zeros.raw"}"; '
        'format "raw" }\n')
    config = write_config(tmp_path)
    result = doctor_cli("--config", str(config), "doctor", "--json", env={"XDG_CONFIG_HOME": str(tmp_path)})
    by = {f["check"]: f for f in json.loads(result.stdout)}
    assert by["microphone"]["ok"], by["microphone"]
    level = by["microphone level"]
    assert not level["ok"] and "silence" in level["detail"] and "unmute" in level["fix"]
    assert result.returncode == 1


def test_a_missing_portaudio_names_the_debian_package(tmp_path):
    config = write_config(tmp_path)
    code = WITHOUT_PORTAUDIO + f"""
from console.cli import main
sys.exit(main(["--config", {str(config)!r}, "doctor", "--json"]))
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert result.returncode == 1, result.stderr
    by = {f["check"]: f for f in json.loads(result.stdout)}
    assert not by["PortAudio"]["ok"] and "libportaudio2" in by["PortAudio"]["fix"]
    assert by["microphone"]["status"] == "skip"


# ------------------------------------------------------------------------------------------- the files


def test_a_corrupt_pose_file_fails_and_is_left_alone(tmp_path):
    poses = tmp_path / "poses.toml"
    poses.write_text("version = 1\n[poses]\ntray = [0, 45\n")
    before = poses.read_bytes()
    found = doctor(write_config(tmp_path, poses=poses))
    assert not found["pose file"].ok and str(poses) in found["pose file"].detail
    assert "move it aside" in found["pose file"].fix
    assert poses.read_bytes() == before, "the doctor reads, it never moves the user's file"


def test_a_corrupt_config_fails_and_the_rest_still_runs(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text("[link]\nbaud = 1234\n")
    found = doctor(config)
    assert not found["config"].ok and "[link] baud" in found["config"].detail
    assert "armconsole config --check" in found["config"].fix
    assert found["recognizer"].ok, "the other checks ran on the built-in defaults"
    assert found["serial port"].status == "skip", "its port is unknown: no claim about the simulated arm"
    config.write_text("[link\nport = \n")
    assert not doctor(config)["config"].ok


# ------------------------------------------------------------------------------ firmware versions (pure)


@pytest.mark.parametrize(("line", "ok"), [
    ("ARMFW 1.2.0+d371c4a7", True), ("ARMFW 1.3.1+unknown", True), ("ARMFW 1.1.0", False),
    ("ARMFW 1.0.0", False), ("ARMFW 2.0.0+0123abcd", False),
])
def test_the_firmware_version_is_held_against_the_consoles(line, ok):
    finding = board_checks.firmware_finding(board_checks.Board(9600, line, "armfw"))
    assert finding.ok is ok
    if not ok:
        assert "armfw-9600.hex" in finding.fix


def test_parse_armfw():
    assert board_checks.parse_armfw("ARMFW 1.2.0+1a2b3c4d") == ((1, 2, 0), "1a2b3c4d")
    assert board_checks.parse_armfw("ARMFW 1.1.0") == ((1, 1, 0), None)
    assert board_checks.parse_armfw("SSC32-V2.50USB") is None


def test_all_ok_counts_info_as_fine_and_skips_as_not():
    fine = Finding("a", True, "x", "", "info")
    assert all_ok([fine]) and not all_ok([fine, Finding("b", False, "not checked: a failed", "", "skip")])
