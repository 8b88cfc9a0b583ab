"""Who may connect: a bearer token (when set) and the WebSocket's Origin.

* With a token, every HTTP request carries it as ``Authorization: Bearer T``, ``?token=T`` or
  the cookie the page sets when it is opened with ``?token=T`` (``SameSite=Strict``,
  ``HttpOnly``); otherwise 401. Compared in constant time (``hmac.compare_digest``).
* The WebSocket carries it the same ways; otherwise it is closed with 1008.
* A WebSocket's ``Origin`` (sent by every browser) must be the server's own host
  (``Host`` header) or one of ``--allow-origin``; otherwise closed with 1008. A client that
  sends no Origin (not a browser) is not subject to it.
"""

from __future__ import annotations

import hmac
from urllib.parse import urlsplit

from starlette.requests import HTTPConnection

COOKIE = "quadteleop_token"


def presented_token(conn: HTTPConnection) -> str | None:
    auth = conn.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    return conn.query_params.get("token") or conn.cookies.get(COOKIE)


def token_ok(conn: HTTPConnection, token: str | None) -> bool:
    if not token:
        return True
    given = presented_token(conn)
    if given is None:
        return False
    return hmac.compare_digest(given.encode("utf-8", "replace"), token.encode("utf-8"))


def origin_ok(conn: HTTPConnection, allowed: tuple[str, ...] = ()) -> bool:
    origin = conn.headers.get("origin")
    if origin is None:
        return True
    if origin in allowed:
        return True
    host = conn.headers.get("host", "")
    parts = urlsplit(origin)
    return bool(parts.netloc) and parts.netloc.lower() == host.lower() and parts.scheme in (
        "http", "https")
