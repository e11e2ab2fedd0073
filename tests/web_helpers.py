"""A running ``armconsole serve`` and a real headless browser on it, for tests/test_web_serve.py.

``ServeProcess`` starts the server (``--sim``: its one simulated arm) on a free port and knows its consoles
(the server's children that are not armsim). ``Browser`` drives Debian's chromium through chromedriver
(selenium) and reads the console's terminal text out of the page.

Reading the page: textual-serve's xterm.js draws with its WebGL or canvas renderer, so the rows are pixels,
not DOM text, and the page keeps its Terminal object inside a closure. A script installed before the page's
own (``Page.addScriptToEvaluateOnNewDocument``) puts a setter for ``_core`` on ``Object.prototype``: the
public xterm ``Terminal`` constructor assigns ``this._core``, the setter keeps that Terminal as
``window.__armconsoleTerminal`` and then defines the property normally. The test reads xterm's own buffer,
what the terminal shows, row by row. Test-only: nothing is added to the served page.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

from tests.helpers import REPO, in_ci, missing, require_tool, wait_until

TERMINAL_HOOK = """
Object.defineProperty(Object.prototype, '_core', {
  configurable: true,
  set(value) {
    if (typeof this.loadAddon === 'function' && !window.__armconsoleTerminal) {
      window.__armconsoleTerminal = this;
    }
    Object.defineProperty(this, '_core', {value, writable: true, configurable: true, enumerable: true});
  },
});
"""

READ_TERMINAL = """
const term = window.__armconsoleTerminal;
if (!term) { return null; }
const buffer = term.buffer.active, rows = [];
for (let y = 0; y < term.rows; y++) {
  const line = buffer.getLine(buffer.viewportY + y);
  rows.push(line ? line.translateToString(true) : '');
}
return rows.join('\\n');
"""


def free_port(host: str) -> int:
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class ServeProcess:
    """``python -m console serve --sim ...`` with its output collected line by line."""

    def __init__(self, tmp_path: Path, host: str = "127.0.0.1", extra: tuple[str, ...] = (),
                 config: str = "") -> None:
        """``config``: the text of the consoles' config file (their default location, under the test's
        XDG_CONFIG_HOME)."""
        self.host = host
        self.port = free_port(host)
        self.lock_dir = tmp_path / "locks"
        self.env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "cfg"), "XDG_DATA_HOME": str(tmp_path / "data"),
                    "XDG_STATE_HOME": str(tmp_path / "state"), "ARMCONSOLE_LOCK_DIR": str(self.lock_dir)}
        self.env.pop("ARMCONSOLE_CONFIG", None)
        if config:
            (tmp_path / "cfg" / "armconsole").mkdir(parents=True, exist_ok=True)
            (tmp_path / "cfg" / "armconsole" / "config.toml").write_text(config)
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [sys.executable, "-m", "console", "serve", "--sim", "--host", host, "--port", str(self.port),
             "--no-demo", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=self.env,
            start_new_session=True,  # its own process group: the teardown can end its consoles too
        )
        threading.Thread(target=self._collect, daemon=True).start()
        self.url = wait_until(lambda: self._find(r"open (http://\S+)"), 60,
                              lambda: f"the server printed its URL; it said: {self.output()}", 0.05)
        self.sim_path = self._find(r"simulated arm on (\S+)")
        assert self.sim_path, self.output()

    def _collect(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def _find(self, pattern: str) -> str | None:
        for line in list(self.lines):
            match = re.search(pattern, line)
            if match:
                return match.group(1)
        return None

    def output(self) -> str:
        return "\n".join(self.lines[-60:])

    def children(self) -> list[tuple[int, str]]:
        """(pid, command line) of the server's live children."""
        out = subprocess.run(["pgrep", "-P", str(self.process.pid)], capture_output=True, text=True).stdout
        found = []
        for pid in (int(p) for p in out.split()):
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":
                found.append((pid, cmdline))
        return found

    def consoles(self) -> list[int]:
        """The console processes (one per open tab)."""
        return [pid for pid, cmdline in self.children() if "armsim" not in cmdline]

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                pass
        try:  # whatever of its group is left (a console that did not quit): the test fails on it elsewhere
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait(10)


def require_selenium():
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing("the Python package selenium (pip install -e '.[dev]')")


class Browser:
    """Headless chromium driven by selenium, with the terminal hook installed."""

    def __init__(self, screenshots: Path | None = None) -> None:
        require_selenium()
        chromium = require_tool("chromium")
        driver_path = require_tool("chromedriver")
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        options = webdriver.ChromeOptions()
        options.binary_location = chromium
        for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1800,1000",
                    "--disable-gpu"):
            options.add_argument(arg)
        self.driver = webdriver.Chrome(service=Service(driver_path), options=options)
        self.ci = in_ci()

    def open(self, url: str) -> None:
        """Open ``url`` in a new tab (the first tab stays blank, so closing this one leaves the browser up)."""
        self.driver.switch_to.new_window("tab")
        # Per tab: CDP's page scripts belong to the tab they were added to.
        self.driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": TERMINAL_HOOK})
        self.driver.get(url)

    def close_tab(self) -> None:
        self.driver.close()
        self.driver.switch_to.window(self.driver.window_handles[0])

    def text(self) -> str:
        try:
            return self.driver.execute_script(READ_TERMINAL) or ""
        except Exception:  # noqa: BLE001 - a page between loads: nothing to read yet
            return ""

    def wait_text(self, pattern: str, timeout: float = 60, what: str | None = None) -> re.Match:
        return wait_until(lambda: re.search(pattern, self.text()), timeout,
                          lambda: f"{what or pattern!r} appeared in the page; it shows:\n{self.text()}", 0.1)

    def keys(self, *keys: str) -> None:
        """Type into the terminal (xterm's input element has the focus)."""
        from selenium.webdriver.common.by import By

        box = self.driver.find_element(By.CSS_SELECTOR, ".xterm-helper-textarea")
        box.send_keys(*keys)

    def ctrl(self, key: str) -> None:
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.keys import Keys

        ActionChains(self.driver).key_down(Keys.CONTROL).send_keys(key).key_up(Keys.CONTROL).perform()

    def screenshot(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.driver.save_screenshot(str(path))

    def quit(self) -> None:
        self.driver.quit()
