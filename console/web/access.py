"""Who may open the console in a browser: loopback freely, any other address only with the access token.

Anyone who can load the page controls the arm (it is the full console: jog, poses, e-stop and resume), and
textual-serve has no authentication of its own. So ``armconsole serve`` binds 127.0.0.1 by default, and on
any other address (even another loopback one such as 127.0.0.2, which is what the tests use to stand for a
network address) every request must carry the access token, checked by an aiohttp middleware *before* any
handler runs: a wrong or missing token is a 403 and no console process is started.

How the token rides along: the printed URL carries it as ``?token=...``; the page served for it sets a cookie
(HttpOnly, SameSite=Strict, path /) holding the same token, and every later request of that page (its
scripts, and the websocket whose connection starts the console: textual-serve's JavaScript adds its own query
to the websocket URL, so the token cannot be appended there) is checked through that cookie. The comparison
is constant-time. The token is no substitute for TLS: on a network, put a reverse proxy with TLS in front.
"""

from __future__ import annotations

import hmac
import re
import secrets
from collections.abc import Awaitable, Callable
from pathlib import Path

from aiohttp import web

from console.errors import UserError

TOKEN_PARAM = "token"
COOKIE = "armconsole_token"
MIN_TOKEN_CHARS = 16
_TOKEN_CHARS = re.compile(r"[A-Za-z0-9._~-]+")  # URL-safe as it is: printed in the URL unescaped
LOOPBACK_HOSTS = frozenset({"127.0.0.1", "::1", "localhost"})

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


def needs_token(host: str) -> bool:
    """True for every bind address but the machine's own loopback (127.0.0.1, ::1, localhost)."""
    return host not in LOOPBACK_HOSTS


def new_token() -> str:
    """A fresh random token (192 bits), URL-safe."""
    return secrets.token_urlsafe(24)


def read_token_file(path: Path) -> str:
    """The token kept in ``path`` (surrounding whitespace ignored); a clear UserError for anything unusable."""
    try:
        token = path.read_text(encoding="utf-8").strip()
    except FileNotFoundError:
        raise UserError(f"token file {path} does not exist: create it with a random token, e.g. "
                        f"`python3 -c 'import secrets; print(secrets.token_urlsafe(24))' > {path}`") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"cannot read the token file {path}: {getattr(err, 'strerror', None) or err}") from None
    if not token:
        raise UserError(f"token file {path} is empty: put a random token of at least {MIN_TOKEN_CHARS} "
                        "characters in it")
    if len(token) < MIN_TOKEN_CHARS or not _TOKEN_CHARS.fullmatch(token):
        raise UserError(f"the token in {path} must be at least {MIN_TOKEN_CHARS} characters of A-Z a-z 0-9 . _ ~ -")
    return token


def token_middleware(token: str) -> Callable[[web.Request, Handler], Awaitable[web.StreamResponse]]:
    """An aiohttp middleware that refuses (403) every request without ``token``, before its handler runs."""

    @web.middleware
    async def check_token(request: web.Request, handler: Handler) -> web.StreamResponse:
        given = request.query.get(TOKEN_PARAM)
        from_query = given is not None
        if given is None:
            given = request.cookies.get(COOKIE)
        if given is None or not hmac.compare_digest(given.encode(), token.encode()):
            raise web.HTTPForbidden(text="armconsole: this console needs its access token (the URL printed "
                                         "by `armconsole serve`)\n")
        response = await handler(request)
        if from_query and not response.prepared:
            response.set_cookie(COOKIE, token, httponly=True, samesite="Strict", path="/")
        return response

    return check_token
