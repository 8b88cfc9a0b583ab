"""Clients, the driver and the state broadcast of the web process.

* One driver at a time: ``take`` when nobody drives, a forced ``take`` over someone (who is
  told), ``release``, and a driver that disconnects has released.
* Every client gets the **newest** state only: a one-slot mailbox and a sender task per
  client, so a slow client skips states instead of queueing them (no head-of-line backlog).
  Errors, driver changes and cues go on a short priority queue before the next state.
* The last 10 s of states are kept for the ``welcome`` message.

Example (inside the app)::

    hub = Hub(loop_handle, settings, asyncio.get_running_loop())
    loop_handle.subscribe(hub.on_batch)
    hub.add_state_field("job", lambda: None)
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from .settings import Settings

log = logging.getLogger("quadteleop.hub")

HISTORY_S = 10.0
#: errors, driver changes and cues waiting for a client (bounded; the rate limit keeps
#: errors to about 500 a second)
PRIORITY_MAX = 1024
#: per client: at most this many messages a second; the excess is dropped
RATE_LIMIT = 500


class Client:
    """One WebSocket connection."""

    def __init__(self, ws: Any, client_id: str) -> None:
        self.ws = ws
        self.id = client_id
        self.echo: dict | None = None
        self.latest: str | None = None
        self.priority: deque[str] = deque(maxlen=PRIORITY_MAX)
        self.wake = asyncio.Event()
        self.sent_states = 0
        self.skipped_states = 0
        self.connected_at = time.time()
        self._win_start = 0.0
        self._win_count = 0
        self._last_limit_error = 0.0
        self.dropped = 0
        self.task: asyncio.Task | None = None

    def offer_state(self, text: str) -> None:
        if self.latest is not None:
            self.skipped_states += 1
        self.latest = text
        self.wake.set()

    def send(self, msg: dict) -> None:
        self.priority.append(json.dumps(msg, separators=(",", ":")))
        self.wake.set()

    def admit(self, now: float) -> tuple[bool, bool]:
        """Rate limit: (admit this message, send a rate-limit error now)."""
        if now - self._win_start >= 1.0:
            self._win_start, self._win_count = now, 0
        self._win_count += 1
        if self._win_count <= RATE_LIMIT:
            return True, False
        self.dropped += 1
        tell = now - self._last_limit_error >= 1.0
        if tell:
            self._last_limit_error = now
        return False, tell

    async def run_sender(self) -> None:
        ws = self.ws
        while True:
            await self.wake.wait()
            self.wake.clear()
            while self.priority:
                await ws.send_text(self.priority.popleft())
            if self.latest is not None:
                text, self.latest = self.latest, None
                await ws.send_text(text)
                self.sent_states += 1


class Hub:
    """See the module docstring."""

    def __init__(self, loop_handle: Any, settings: Settings, aloop: asyncio.AbstractEventLoop,
                 server_info: dict | None = None) -> None:
        self.loop = loop_handle
        self.settings = settings
        self.aloop = aloop
        self.server_info = server_info or {}
        self.clients: dict[str, Client] = {}
        self.driver: str | None = None
        self.history: deque[str] = deque(maxlen=int(HISTORY_S * min(settings.state_hz, 50.0)))
        self._fields: dict[str, Callable[[], Any]] = {}
        self._batches = 0
        self._every = max(1, round(50.0 / settings.state_hz)) if settings.state_hz < 50 else 1
        self.last_state: dict | None = None

    # -- extension points --------------------------------------------------------------------
    def add_state_field(self, name: str, fn: Callable[[], Any]) -> None:
        """Add ``name: fn()`` to every state message (``fn`` runs at 50 Hz; keep it cheap)."""
        self._fields[name] = fn

    def broadcast(self, msg: dict) -> None:
        """Send ``msg`` to every client, ahead of their next state (call on the event loop)."""
        for c in list(self.clients.values()):
            c.send(msg)

    def broadcast_threadsafe(self, msg: dict) -> None:
        self.aloop.call_soon_threadsafe(self.broadcast, msg)

    # -- state ---------------------------------------------------------------------------------
    def on_batch(self, batch: dict) -> None:
        """From the loop's reader thread: hand the newest state to the event loop."""
        self._batches += 1
        if self._batches % self._every:
            return
        try:
            self.aloop.call_soon_threadsafe(self._publish, batch["state"])
        except RuntimeError:  # the event loop is closed (shutting down)
            pass

    def _publish(self, st: dict) -> None:
        msg = {"type": "state"}
        for key in ("t", "raw", "filtered", "robot", "safety", "driver", "filter", "loop",
                    "replay"):
            msg[key] = st.get(key)
        msg["driver"] = self.driver
        msg["backend"] = self.settings.backend
        for name, fn in self._fields.items():
            try:
                msg[name] = fn()
            except Exception:
                log.exception("state field %s failed", name)
                msg[name] = None
        self.last_state = msg
        try:
            base = json.dumps(msg, separators=(",", ":"), allow_nan=False, default=_plain)[:-1]
        except ValueError:  # a NaN from the backend: JSON has none, send null instead
            base = json.dumps(_no_nan(msg), separators=(",", ":"), default=_plain)[:-1]
        self.history.append(base + ',"echo":null}')
        echo_client, echo = st.get("echo_client"), st.get("echo")
        for c in list(self.clients.values()):
            if echo_client == c.id:
                c.echo = echo
            role = "driver" if c.id == self.driver else "viewer"
            e = "null" if c.echo is None else json.dumps(c.echo, separators=(",", ":"))
            c.offer_state(f'{base},"echo":{e},"role":"{role}"}}')

    # -- clients ---------------------------------------------------------------------------------
    def register(self, ws: Any) -> Client:
        cid = "c-" + secrets.token_hex(4)
        c = Client(ws, cid)
        self.clients[cid] = c
        info = {**self.server_info, "state_hz": self.settings.state_hz,
                "watchdog_ms": round(self.settings.watchdog_s * 1000)}
        welcome = ('{"type":"welcome","client_id":"' + cid + '","history":['
                   + ",".join(self.history) + '],"server":'
                   + json.dumps(info, separators=(",", ":")) + "}")
        c.priority.append(welcome)
        c.wake.set()
        c.task = asyncio.ensure_future(self._sender(c))
        return c

    async def _sender(self, c: Client) -> None:
        try:
            await c.run_sender()
        except Exception:  # the socket went away: the receive side unregisters
            pass

    def unregister(self, c: Client) -> None:
        self.clients.pop(c.id, None)
        if c.task is not None:
            c.task.cancel()
        if self.driver == c.id:
            self._set_driver(None, "disconnected")

    def _set_driver(self, new: str | None, reason: str) -> None:
        prev = self.driver
        self.driver = new
        self.loop.control("driver", client_id=new)
        self.broadcast({"type": "driver", "driver": new, "previous": prev, "reason": reason})

    def take(self, c: Client, force: bool) -> str | None:
        """Make ``c`` the driver; returns an error message or None."""
        if self.driver == c.id:
            return None
        if self.driver is not None and not force:
            return (f"{self.driver} drives; send take with force=true to take over "
                    "(they will be told)")
        self._set_driver(c.id, "taken" if self.driver is not None else "took")
        return None

    def release(self, c: Client) -> str | None:
        if self.driver != c.id:
            return "you are not the driver"
        self._set_driver(None, "released")
        return None

    def status(self) -> dict:
        return {
            "driver": self.driver,
            "clients": [{"id": c.id, "role": "driver" if c.id == self.driver else "viewer",
                         "sent_states": c.sent_states, "skipped_states": c.skipped_states,
                         "dropped_messages": c.dropped,
                         "connected_s": round(time.time() - c.connected_at, 1)}
                        for c in self.clients.values()],
        }

    async def close(self) -> None:
        for c in list(self.clients.values()):
            if c.task is not None:
                c.task.cancel()


def _plain(x: Any) -> Any:
    """JSON for numpy scalars and other simple objects in extra state fields."""
    if hasattr(x, "item"):
        return x.item()
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def _no_nan(x: Any) -> Any:
    if isinstance(x, float):
        return x if x == x and abs(x) != float("inf") else None
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_no_nan(v) for v in x]
    return x
