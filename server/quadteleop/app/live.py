"""A real ``quadteleop serve`` in its own process, on free loopback ports (tests, benchmarks).

Example::

    with LiveServer(tmp_path) as srv:
        httpx.get(srv.url + "/api/status").json()
        async with websockets.connect(srv.ws_url) as ws: ...
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    """A TCP port that is free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """``python -m quadteleop serve`` on free ports; ``stop()`` or ``kill()`` ends it."""

    def __init__(self, data_dir: str | Path, *args: str, token: str | None = None,
                 viser: bool = True, timeout_s: float = 60.0, env: dict | None = None) -> None:
        self.port, self.viser_port = free_port(), free_port()
        self.data_dir = Path(data_dir)
        self.token = token
        cmd = [sys.executable, "-m", "quadteleop", "serve", "--port", str(self.port),
               "--viser-port", str(self.viser_port), "--data", str(self.data_dir), *args]
        if token:
            cmd += ["--token", token]
        if not viser:
            cmd += ["--no-viser"]
        self.cmd = cmd
        self.env = {**os.environ, **(env or {})}
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen | None = None
        self.log = self.data_dir / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        q = f"?token={self.token}" if self.token else ""
        return f"ws://127.0.0.1:{self.port}/ws{q}"

    def headers(self) -> dict:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def start(self) -> LiveServer:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self._logf = open(self.log, "ab")
        self.proc = subprocess.Popen(self.cmd, stdout=self._logf, stderr=subprocess.STDOUT,
                                     env=self.env, start_new_session=True)
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.tail()}")
            try:
                r = httpx.get(self.url + "/api/status", headers=self.headers(), timeout=1.0)
                if r.status_code == 200 and r.json().get("loop", {}).get("ticks", 0) > 0:
                    return self
            except (httpx.HTTPError, ValueError):
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not answer within {self.timeout_s} s:\n{self.tail()}")

    def tail(self, n: int = 30) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def kill(self) -> None:
        """kill -9 of the whole process group (the server and its loop process)."""
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()
        if getattr(self, "_logf", None):
            self._logf.close()

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
