"""``armconsole serve`` in a real browser (Debian's headless chromium via selenium) on the simulated arm.

What the browser does is checked on the page (xterm's buffer, tests/web_helpers.py); what the arm does is
checked through the board's own STATUS, read by the test's ArmLink once the tab's console has let go of the
arm (one owner per arm: while a tab is open, its console owns the port and the test could only be refused).
The server's one simulated arm outlives the tabs, so the test reads exactly the arm the tab drove.
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import signal
import urllib.error
import urllib.request

import pytest

from console.arm.model import ArmModel
from console.arm.servo import angle_to_pulse
from console.link.protocol import Status
from tests.helpers import REPO, wait_until
from tests.link_helpers import frames_pass, running_link
from tests.web_helpers import Browser, ServeProcess

#: The committed screenshot; a test run rewrites it only when asked (ARMCONSOLE_UPDATE_SCREENSHOTS=1), so the
#: suite leaves the work tree as it found it.
SCREENSHOT = REPO / "docs" / "screenshots" / "web-console.png"
BASE = ArmModel.lynx6().joints[0]
PANELS = ("Joints", "Arm", "Voice", "Intent", "Link", "Log")


@pytest.fixture
def server(tmp_path, armsim_binary):
    serve = ServeProcess(tmp_path)
    try:
        yield serve
    finally:
        serve.stop()


@pytest.fixture
def browser():
    chrome = Browser()
    try:
        yield chrome
    finally:
        chrome.quit()


def board_status(path: str, hold_frames: int = 0) -> tuple[Status, Status]:
    """The board's STATUS now and ``hold_frames`` of its own frames later (a fresh link, closed after)."""

    async def read() -> tuple[Status, Status]:
        async with running_link(path) as link:
            first = await link.request_status()
            later = await frames_pass(link, hold_frames, first) if hold_frames else first
            return first, later

    return asyncio.run(read())


def base_row(text: str) -> tuple[float, float] | None:
    """The joints panel's base row: (degrees now, target degrees); an arrow between them while moving."""
    match = re.search(r"base\s+([+-]\d+\.\d)\s*→?\s*([+-]\d+\.\d)\s+\d+", text)
    return (float(match.group(1)), float(match.group(2))) if match else None


def open_console(server: ServeProcess, browser: Browser, url: str | None = None) -> str:
    """Open a tab, wait for the panels and the link up; the tab's console process must be running."""
    browser.open(url or server.url)
    browser.wait_text(r"■ up", 90, "the link panel says up")
    # The engine's start ends with the microphone (none here): keys act once the log says so.
    text = browser.wait_text(r"listening off", 90, "the engine finished starting").string
    wait_until(lambda: len(server.consoles()) == 1, 30, "one console runs for the tab")
    return text


def close_and_wait_released(server: ServeProcess, browser: Browser) -> None:
    browser.close_tab()
    wait_until(lambda: not server.consoles(), 30,
               lambda: f"the tab's console exited; the server said:\n{server.output()}", 0.05)


def test_the_console_in_a_browser_jogs_estops_and_lets_go_when_closed(server, browser, tmp_path):
    text = open_console(server, browser)
    for panel in PANELS:
        assert panel in text, f"the {panel} panel is on the page"
    browser.wait_text(r"base\s+\+0\.0\s+\+0\.0", 30, "the base at home")
    browser.wait_text(r"■ up", 30, "the link up (again, on a loaded machine) for the screenshot")
    shot = tmp_path / SCREENSHOT.name
    browser.screenshot(shot)
    assert shot.read_bytes().startswith(b"\x89PNG"), "the page was saved as a PNG"
    if os.environ.get("ARMCONSOLE_UPDATE_SCREENSHOTS"):
        shutil.copyfile(shot, SCREENSHOT)

    browser.keys("q")  # base + one step (5 degrees by default): a tap on the jog key
    wait_until(lambda: base_row(browser.text()) == (5.0, 5.0), 30,
               lambda: f"the page shows the base at +5.0; it shows:\n{browser.text()}", 0.1)
    browser.ctrl("c")
    browser.wait_text(r"■ E-STOP ■\s+motion locked", 30, "the e-stop banner (the footer always names the key)")

    close_and_wait_released(server, browser)
    status, later = board_status(server.sim_path, hold_frames=25)
    expected = angle_to_pulse(BASE.servo, 5.0)
    assert abs(status.pulses[BASE.channel] - expected) <= 2, (status.pulses, expected)
    assert not status.moving and later.pulses == status.pulses, "the arm holds where the jog left it"


def test_closing_the_tab_mid_motion_stops_the_arm(tmp_path, armsim_binary, browser):
    """A slow motion (10 % speed: 80 degrees take seconds), and the tab closed while it runs."""
    server = ServeProcess(tmp_path, config="[motion]\nspeed_percent = 10\n")
    try:
        _close_mid_motion(server, browser)
    finally:
        server.stop()


def _close_mid_motion(server: ServeProcess, browser: Browser) -> None:
    open_console(server, browser)
    start = base_row(browser.wait_text(r"base\s+\+0\.0\s+\+0\.0", 30).string)
    assert start == (0.0, 0.0)
    browser.keys(":")
    # Letters jog until the command line has the focus: wait for its footer before typing.
    browser.wait_text(r"\^c E-STOP\s+/ Type", 30, "the command line took the focus")
    browser.keys("turn the base left 80 degrees\n")
    moving = wait_until(lambda: (row := base_row(browser.text())) and abs(row[0]) >= 10 and row, 60,
                        lambda: f"the base moved 10 degrees; the page shows:\n{browser.text()}", 0.05)
    goal = moving[1]
    assert abs(goal) == 80, moving
    close_and_wait_released(server, browser)
    status, later = board_status(server.sim_path, hold_frames=25)
    pulse = status.pulses[BASE.channel]
    start_us, goal_us = angle_to_pulse(BASE.servo, 0.0), angle_to_pulse(BASE.servo, goal)
    assert abs(pulse - start_us) >= abs(angle_to_pulse(BASE.servo, 10.0) - start_us) - 2, "it had moved"
    assert abs(goal_us - pulse) >= abs(goal_us - start_us) // 4, (
        f"the arm stopped well short of the goal ({pulse} us, goal {goal_us} us): the closed tab halted it")
    assert not status.moving and later.pulses == status.pulses, "and it holds there"


def test_a_second_tab_is_refused_while_the_first_owns_the_arm(server, browser):
    open_console(server, browser)
    first = server.consoles()[0]
    browser.open(server.url)
    browser.wait_text(rf"in use by process {first} \(started at ", 90, "the second tab names the owner")
    assert first in server.consoles()


def _alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as err:
        return err.code


def test_beyond_loopback_the_token_is_checked_before_any_console_starts(tmp_path, armsim_binary, browser):
    server = ServeProcess(tmp_path, host="127.0.0.2")
    try:
        token = re.search(r"\?token=([\w.~-]+)", server.url).group(1)
        base = f"http://127.0.0.2:{server.port}"
        assert server.url == f"{base}/?token={token}", "the full URL, printed once"
        assert sum("token=" in line for line in server.lines) == 1
        wrong = token[:-1] + ("y" if token.endswith("x") else "x")  # one character off; never the token itself
        for path in ("/", "/ws?width=80&height=24", "/static/js/textual.js", f"/?token={wrong}"):
            assert _status(base + path) == 403, path
        browser.open(f"{base}/")  # the page without the token: refused, and no console
        assert "403" in browser.driver.title or "access token" in browser.driver.page_source
        assert server.consoles() == [], "nothing started for a refused request"
        browser.close_tab()

        open_console(server, browser, server.url)  # the token's cookie carries it to the websocket
        close_and_wait_released(server, browser)
    finally:
        server.stop()


def test_token_file_errors_are_one_clear_line(tmp_path):
    import subprocess
    import sys

    empty = tmp_path / "empty"
    empty.write_text("  \n")
    for path, words in ((tmp_path / "missing", "does not exist"), (empty, "is empty")):
        result = subprocess.run([sys.executable, "-m", "console", "serve", "--host", "127.0.0.2",
                                 "--token-file", str(path)], capture_output=True, text=True, cwd=REPO, timeout=60)
        assert result.returncode != 0 and words in result.stderr and "Traceback" not in result.stderr, result.stderr



def test_a_killed_server_does_not_leave_its_console_owning_the_arm(server, browser):
    open_console(server, browser)
    console = server.consoles()[0]
    os.kill(server.process.pid, signal.SIGKILL)  # no quit for the tab's console: only its parent's death
    server.process.wait(10)
    wait_until(lambda: not _alive(console), 30, "the orphaned console stopped the arm and exited")
