"""Helpers for the page's end-to-end tests: Debian's Chromium, console capture, server probes.

Example::

    browser = launch_chromium(playwright)
    page, log = open_dashboard(browser, server.url)
    drive = ServerProbe(server)
    drive.wait_for(lambda st: st["robot"]["x"] > 0.1, timeout_s=10)
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from typing import Any

import httpx
import pytest
from websockets.sync.client import connect

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run"]


def require_chromium() -> str:
    """The Chromium binary; skip when it is missing (fail instead when ``CI`` is set)."""
    if os.path.exists(CHROMIUM) or shutil.which("chromium") == CHROMIUM:
        return CHROMIUM
    msg = f"{CHROMIUM} is missing (apt-get install -y chromium; .ci/run installs it)"
    if os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


def launch_chromium(pw: Any, **kw: Any) -> Any:
    """Headless Debian Chromium through Playwright (never a downloaded browser)."""
    return pw.chromium.launch(executable_path=require_chromium(), args=CHROMIUM_ARGS, **kw)


class PageLog:
    """Console errors, page errors, failed requests and every requested host of one page."""

    def __init__(self, page: Any) -> None:
        self.errors: list[str] = []
        self.hosts: set[str] = set()
        page.on("console", self._console)
        page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        page.on("requestfailed", self._failed)
        page.on("request", self._request)

    def _console(self, msg: Any) -> None:
        if msg.type == "error":
            self.errors.append(f"console.error: {msg.text} @ {msg.location.get('url', '')}")

    def _failed(self, req: Any) -> None:
        # the iframe's page load is cancelled on purpose when the 3-D view is hidden or reloaded
        if req.url.startswith(("about:", "data:")):
            return
        # an in-memory object URL whose read was cancelled (seen once in 3 runs, from no code
        # of the page's): nothing left the browser
        if req.url.startswith("blob:") and "ERR_ABORTED" in str(req.failure):
            return
        if req.resource_type == "document" and "ERR_ABORTED" in str(req.failure):
            return
        self.errors.append(f"request failed: {req.url} ({req.failure})")

    def _request(self, req: Any) -> None:
        url = req.url
        if "://" in url and not url.startswith(("data:", "about:", "blob:")):
            self.hosts.add(url.split("://", 1)[1].split("/", 1)[0].rsplit(":", 1)[0])


def open_dashboard(browser: Any, base_url: str, *, viewport: tuple[int, int] = (1280, 800),
                   has_touch: bool = False, query: str = "testhook=1",
                   ready_states: int = 5) -> tuple[Any, Any, PageLog]:
    """A new context and page on the dashboard, once it has received ``ready_states`` states."""
    ctx = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]},
                              has_touch=has_touch)
    page = ctx.new_page()
    log = PageLog(page)
    page.goto(f"{base_url}/?{query}")
    page.wait_for_function(
        f"window.quadteleop && window.quadteleop.counts().state >= {ready_states}",
        timeout=30_000)
    return ctx, page, log


def take_control(page: Any, timeout_ms: float = 10_000) -> None:
    """Click "Take control" and wait until the page's state says it drives."""
    page.click("#btn-take", timeout=timeout_ms)
    page.wait_for_function("window.quadteleop.role() === 'driver'", timeout=timeout_ms)


class ServerProbe:
    """The server's own view of the robot (``GET /api/status``), independent of the page."""

    def __init__(self, server: Any) -> None:
        self.url = server.url
        self.headers = server.headers()

    def status(self) -> dict:
        r = httpx.get(self.url + "/api/status", headers=self.headers, timeout=5.0)
        r.raise_for_status()
        return r.json()

    def wait_for(self, pred: Callable[[dict], bool], timeout_s: float = 10.0,
                 what: str = "condition") -> dict:
        """Poll the status until ``pred(status)``; the last status is in the error otherwise."""
        deadline = time.monotonic() + timeout_s
        st: dict = {}
        while time.monotonic() < deadline:
            st = self.status()
            if pred(st):
                return st
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}: "
                             f"robot={st.get('robot')} safety={st.get('safety')}")

    def endpoints(self) -> set[str]:
        """The ``METHOD path`` pairs of the server's OpenAPI schema."""
        r = httpx.get(self.url + "/openapi.json", headers=self.headers, timeout=5.0)
        r.raise_for_status()
        out = set()
        for path, ops in r.json().get("paths", {}).items():
            for method in ops:
                out.add(f"{method.upper()} {path}")
        return out


def reset_server(server: Any) -> None:
    """Clear an e-stop or a fall, filter back to learned, and leave nobody driving.

    Through a WebSocket client of its own (the ``websockets`` library), as any client would.
    """
    with connect(server.ws_url, open_timeout=10) as ws:
        welcome = json.loads(ws.recv(timeout=10))
        assert welcome["type"] == "welcome"
        for msg in ({"type": "control", "action": "take", "force": True},
                    {"type": "control", "action": "clear", "force": False},
                    {"type": "control", "action": "reset", "force": False},
                    {"type": "filter", "mode": "learned"}):
            ws.send(json.dumps(msg))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            m = json.loads(ws.recv(timeout=5))
            if (m["type"] == "state" and m["driver"] == welcome["client_id"]
                    and not m["safety"]["estop"] and not m["robot"]["fell"]
                    and m["filter"]["mode"] == "learned"):
                break
        ws.send(json.dumps({"type": "control", "action": "release", "force": False}))


def frame_intervals(page: Any, seconds: float) -> list[float]:
    """The page's own ``requestAnimationFrame`` intervals (ms) over ``seconds``."""
    return page.evaluate(
        """(ms) => new Promise((resolve) => {
            const out = []; let last = 0; const end = performance.now() + ms;
            function f(now) {
              if (last) out.push(now - last);
              last = now;
              if (now < end) requestAnimationFrame(f); else resolve(out);
            }
            requestAnimationFrame(f);
        })""", seconds * 1000.0)


def percentile(xs: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) of ``xs`` by nearest rank."""
    s = sorted(xs)
    if not s:
        return float("nan")
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]
