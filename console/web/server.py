"""``armconsole serve``'s web server: textual-serve running ``armconsole run`` once per browser tab.

textual-serve (its JavaScript, xterm.js and fonts are in the wheel; nothing is fetched at run time but a
Google font link the page falls back from) serves a page whose websocket starts one new process of a command
per connection and pipes the terminal both ways. The command is the real console, ``armconsole run`` with
the options given to ``serve``, so a tab shows the same panels, takes the same keys and has the same e-stop.

- **Access**: console/web/access.py (loopback, else the token, checked before any process starts).
- **One simulated arm.** ``armconsole run --sim`` starts an armsim of its own, so two tabs would be two
  separate simulated arms and the port lock would mean nothing. ``serve --sim`` therefore starts ONE
  simulated arm, in this process, behind a stable link in a private temporary directory, and each tab's
  console connects to it with ``--sim-port``: the second tab meets the first one's lock ("the arm on ... is
  in use by process N"), exactly as with a real port, and the arm outlives the tabs (a closed tab leaves it
  holding where it stopped; the next tab adopts that pose). It ends with the server.
- **Closing a tab is a hangup.** textual-serve tells the tab's console to quit when the websocket closes; the
  console's exit path stops the motion and holds before the link closes (console/tui/app.py). Should the
  server itself die, the console notices that its parent is gone and does the same (console/tui/hangup.py).
"""

from __future__ import annotations

import shlex
import socket
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from aiohttp import web
from textual_serve.server import Server

from console.errors import UserError
from console.web.access import TOKEN_PARAM, token_middleware

TITLE = "armconsole"


@dataclass
class ServeOptions:
    """What ``armconsole serve`` was asked for (the CLI builds it)."""

    host: str = "127.0.0.1"
    port: int = 8765
    token: str | None = None  # None: no token asked (loopback)
    sim: bool = False  # one shared simulated arm, started here
    sim_baud: int | None = None  # its wire's pace ([link] baud, as the console's own simulated arm)
    serial_port: str | None = None
    profile: str | None = None
    config: str | None = None
    demo: bool = True
    public_url: str | None = None
    extra_run_args: list[str] = field(default_factory=list)


def console_command(options: ServeOptions, sim_port: str | None) -> str:
    """The shell command textual-serve runs per tab: this Python's ``armconsole run`` with the options.

    ``exec`` makes the console the server's own child (no shell in between), so it can tell when the server
    is gone.
    """
    argv = [sys.executable, "-m", "console"]
    if options.config:
        argv += ["--config", options.config]
    argv.append("run")
    if sim_port is not None:
        argv += ["--sim-port", sim_port]
    elif options.serial_port:
        argv += ["--port", options.serial_port]
    if options.profile is not None:
        argv += ["--profile", options.profile]
    if not options.demo:
        argv.append("--no-demo")
    argv += options.extra_run_args
    return "exec " + shlex.join(argv)


def public_url(options: ServeOptions) -> str:
    """The base URL browsers use: given, else this host and port (the machine's name for a wildcard bind)."""
    if options.public_url:
        return options.public_url.rstrip("/")
    host = options.host
    if host in ("0.0.0.0", "::", ""):
        host = socket.gethostname()
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{options.port}"


class ConsoleServer(Server):
    """textual-serve's server with the token check in front and our own start-up lines."""

    def __init__(self, command: str, options: ServeOptions) -> None:
        super().__init__(command, host=options.host, port=options.port, title=TITLE,
                         public_url=public_url(options))
        self.token = options.token

    @property
    def open_url(self) -> str:
        """What to open in a browser: the page, with the token when one is needed."""
        return f"{self.public_url}/" + (f"?{TOKEN_PARAM}={self.token}" if self.token else "")

    async def _make_app(self) -> web.Application:
        app = await super()._make_app()
        if self.token is not None:
            app.middlewares.append(token_middleware(self.token))
        return app

    async def on_startup(self, app: web.Application) -> None:
        """Listening: say where, once (the only place the token is printed)."""
        print(f"armconsole serve: open {self.open_url}", flush=True)
        if self.token is not None:
            print("armconsole serve: anyone with this URL controls the arm; on a network, put a reverse "
                  "proxy with TLS in front (docs/web.md). Ctrl+C stops.", flush=True)
        else:
            print("armconsole serve: loopback only; anyone on this machine can open it. Ctrl+C stops.",
                  flush=True)


def serve(options: ServeOptions) -> int:
    """Run the server until Ctrl+C / SIGTERM (starting and finally stopping the shared simulated arm)."""
    sim = None
    workdir = None
    if options.sim:
        from console.link.virtual import start_sim

        workdir = tempfile.TemporaryDirectory(prefix="armconsole-serve-")
        sim = start_sim(link_path=Path(workdir.name) / "arm", baud=options.sim_baud)
        print(f"armconsole serve: simulated arm on {sim.path} (pty {sim.pty_path}, pid {sim.pid})", flush=True)
    try:
        server = ConsoleServer(console_command(options, sim.path if sim else None), options)
        try:
            server.serve()
        except OSError as err:
            raise UserError(f"cannot serve on {options.host}:{options.port}: {err.strerror or err}") from None
        return 0
    finally:
        if sim is not None:
            sim.stop()
        if workdir is not None:
            workdir.cleanup()
