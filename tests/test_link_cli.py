"""``armconsole ports`` and ``armconsole sim`` as a user runs them (real subprocesses, real pty)."""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys

import pytest
import serial

from tests.helpers import wait_until

pytestmark = pytest.mark.timeout(60)

CLI = [sys.executable, "-m", "console"]


def test_ports_lists_json_with_device_names():
    out = subprocess.run([*CLI, "ports", "--all", "--json"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    ports = json.loads(out.stdout)["ports"]  # --json is always one object, as for every command
    assert isinstance(ports, list)
    assert all(p["device"].startswith("/dev/") for p in ports)


def test_ports_without_any_explains_what_to_do():
    out = subprocess.run([*CLI, "ports"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0
    assert out.stdout.strip(), "prints ports or advice, never nothing"
    if "no serial ports" in out.stdout:
        assert "--sim" in out.stdout


def read_line(proc: subprocess.Popen, timeout: float = 10.0) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, "armconsole sim printed nothing"
    return proc.stdout.readline().decode().strip()


def test_sim_prints_a_pty_that_speaks_the_firmware_and_stops_on_ctrl_c(armsim_binary, tmp_path):
    link = tmp_path / "ttyARM"
    proc = subprocess.Popen([*CLI, "sim", "--link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        path = read_line(proc)
        assert path == str(link) and os.path.realpath(path).startswith("/dev/pts/")
        with serial.Serial(path, 115200, timeout=1) as port:
            port.write(b"VER\r")
            assert re.fullmatch(rb"ARMFW 1\.2\.0\+([0-9a-f]{8}|unknown)\r", port.read_until(b"\r"))
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0
        wait_until(lambda: not link.is_symlink(), 5, "the simulator removed its link on exit")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sim_without_a_build_says_how_to_build_it(tmp_path):
    env = dict(os.environ, ARMCONSOLE_ARMSIM=str(tmp_path / "missing-armsim"))
    out = subprocess.run([*CLI, "sim"], capture_output=True, text=True, timeout=30, env=env)
    assert out.returncode != 0
    assert "make -C firmware virtual" in out.stderr and "Traceback" not in out.stderr
