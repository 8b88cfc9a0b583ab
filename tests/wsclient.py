"""A real WebSocket client for tests: records every message on a background task.

Example::

    async with Driver(srv.ws_url) as d:
        await d.take()
        await d.stream(1.0, 0.0, True, seconds=1.0)
"""

from __future__ import annotations

import asyncio
import json
import time

import websockets


class Driver:
    def __init__(self, url: str, **connect_kw) -> None:
        self.url = url
        self.kw = connect_kw
        self.ws = None
        self.messages: list[tuple[float, dict]] = []  # (receive time, message)
        self.states: list[tuple[float, dict]] = []
        self.errors: list[dict] = []
        self.others: list[dict] = []
        self.client_id: str | None = None
        self.welcome: dict | None = None
        self.seq = 0
        self._task = None
        self._welcomed = asyncio.Event()

    async def __aenter__(self) -> Driver:
        self.ws = await websockets.connect(self.url, max_size=1 << 24, **self.kw)
        self._task = asyncio.create_task(self._read())
        await asyncio.wait_for(self._welcomed.wait(), 10)
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def close(self) -> None:
        if self.ws is not None:
            await self.ws.close()
        if self._task is not None:
            self._task.cancel()

    async def _read(self) -> None:
        try:
            async for raw in self.ws:
                msg = json.loads(raw)
                now = time.monotonic()
                kind = msg.get("type")
                if kind == "state":
                    self.states.append((now, msg))
                elif kind == "welcome":
                    self.welcome, self.client_id = msg, msg["client_id"]
                    self._welcomed.set()
                elif kind == "error":
                    self.errors.append(msg)
                else:
                    self.others.append(msg)
                self.messages.append((now, msg))
        except websockets.ConnectionClosed:
            pass

    @property
    def state(self) -> dict:
        return self.states[-1][1]

    async def send(self, msg: dict) -> None:
        await self.ws.send(json.dumps(msg))

    async def control(self, action: str, force: bool = False) -> None:
        await self.send({"type": "control", "action": action, "force": force})

    async def take(self, force: bool = False) -> None:
        await self.control("take", force)
        await self.wait_for(lambda s: s.get("driver") == self.client_id, 5)

    async def input(self, v: float, r: float, deadman: bool) -> int:
        self.seq += 1
        await self.send({"type": "input", "seq": self.seq, "v": v, "r": r, "deadman": deadman,
                         "client_time": time.monotonic() * 1000.0})
        return self.seq

    async def stream(self, v: float, r: float, deadman: bool, seconds: float,
                     hz: float = 100.0) -> int:
        """Send the same input at ``hz`` for ``seconds`` (absolute deadlines); the last seq."""
        t0 = time.monotonic()
        k = 0
        seq = self.seq
        while time.monotonic() - t0 < seconds:
            seq = await self.input(v, r, deadman)
            k += 1
            await asyncio.sleep(max(0.0, t0 + k / hz - time.monotonic()))
        return seq

    async def wait_for(self, pred, timeout: float, start: int = 0) -> dict:
        """The first state from index ``start`` on for which ``pred(state)`` holds."""
        deadline = time.monotonic() + timeout
        i = start
        while time.monotonic() < deadline:
            while i < len(self.states):
                if pred(self.states[i][1]):
                    return self.states[i][1]
                i += 1
            await asyncio.sleep(0.005)
        raise TimeoutError(f"no state matched within {timeout} s; last: "
                           f"{self.states[-1][1] if self.states else None}")

    async def reset_robot(self) -> None:
        """Stand the robot up at rest (driver only), release the deadman."""
        await self.input(0.0, 0.0, False)
        await self.control("clear")
        await self.control("reset")
        await asyncio.sleep(0.1)
