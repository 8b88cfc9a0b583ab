"""Benchmarks of the running server: ``quadteleop bench serve-loop`` and ``serve-latency``.

Each starts a real ``quadteleop serve`` (its own process group, viser on), connects one driver
(inputs at 100 Hz, a slowly varying command) and N viewers over real WebSockets, and reads
the loop's own statistics from ``/api/status``. Each reports a baseline from the same run:

* ``serve-loop``: the loop's period error with nobody connected (baseline) against one driver
  and N viewers; the server's CPU use (all its processes) idle and while driving.
* ``serve-latency``: input-to-echo round trip (the client's ``client_time`` back in the
  state that applied it) against a WebSocket ping/pong on the same socket (baseline).
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from .live import LiveServer


def _cpu_seconds(pid: int) -> float:
    """utime + stime (s) of a process and its descendants that are still alive."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
            for task in Path(f"/proc/{p}/task").iterdir():  # children of every thread
                todo.extend(int(c) for c in (task / "children").read_text().split())
        except (OSError, IndexError, ValueError):
            continue
    return total


async def _viewer(url: str, stop: asyncio.Event, counts: list[int]) -> None:
    import websockets

    async with websockets.connect(url, max_size=1 << 24) as ws:
        n = 0
        while not stop.is_set():
            try:
                await asyncio.wait_for(ws.recv(), 0.5)
                n += 1
            except TimeoutError:
                continue
        counts.append(n)


async def _drive(url: str, seconds: float, latencies: list[float], pings: list[float],
                 every: list[float] | None = None) -> int:
    """Drive at 100 Hz for ``seconds``; collect round trips (ms): input → the state that echoes
    it (``latencies``), every input → the first state that covers it (``every``), ping."""
    every = [] if every is None else every
    import websockets

    async with websockets.connect(url, max_size=1 << 24) as ws:
        welcome = json.loads(await ws.recv())
        cid = welcome["client_id"]
        await ws.send(json.dumps({"type": "control", "action": "take", "force": True}))
        sent: dict[int, float] = {}
        last_seen = -1
        done = asyncio.Event()

        async def reader() -> None:
            nonlocal last_seen
            async for raw in ws:
                msg = json.loads(raw)
                if msg.get("type") != "state" or msg.get("driver") != cid:
                    continue
                echo = msg.get("echo")
                if echo and echo["seq"] > last_seen:
                    last_seen = echo["seq"]
                    now = time.monotonic()
                    # the echoed input (what the page shows as latency) ...
                    if echo["seq"] in sent:
                        latencies.append((now - sent[echo["seq"]]) * 1000.0)
                    # ... and every input this state covers (superseded ones included)
                    for k in [k for k in sent if k <= echo["seq"]]:
                        every.append((now - sent.pop(k)) * 1000.0)
                if done.is_set():
                    return

        task = asyncio.create_task(reader())
        t0 = time.monotonic()
        seq = 0
        while time.monotonic() - t0 < seconds:
            seq += 1
            t = time.monotonic() - t0
            v = 0.6 + 0.3 * math.sin(2 * math.pi * t / 8.0)
            r = 0.3 * math.sin(2 * math.pi * t / 11.0)
            now = time.monotonic()
            sent[seq] = now
            await ws.send(json.dumps({"type": "input", "seq": seq, "v": v, "r": r,
                                      "deadman": True, "client_time": now * 1000.0}))
            if seq % 50 == 0:
                p0 = time.monotonic()
                pong = await ws.ping()
                try:
                    await asyncio.wait_for(pong, 1.0)
                    pings.append((time.monotonic() - p0) * 1000.0)
                except TimeoutError:
                    pass
            await asyncio.sleep(max(0.0, t0 + seq / 100.0 - time.monotonic()))
        await ws.send(json.dumps({"type": "input", "seq": seq + 1, "v": 0, "r": 0,
                                  "deadman": False, "client_time": 0}))
        done.set()
        await asyncio.sleep(0.1)
        task.cancel()
        return seq


def _loop_window(srv: LiveServer, seconds: float, busy=None) -> dict:
    """Reset the loop's statistics, wait ``seconds`` (running ``busy`` meanwhile), read them."""
    httpx.post(srv.url + "/api/status/reset-stats", headers=srv.headers(), timeout=5)
    time.sleep(0.1)
    cpu0, t0 = _cpu_seconds(srv.proc.pid), time.monotonic()
    extra = asyncio.run(busy(seconds)) if busy else time.sleep(seconds)
    cpu1, t1 = _cpu_seconds(srv.proc.pid), time.monotonic()
    st = httpx.get(srv.url + "/api/status", headers=srv.headers(), timeout=5).json()["loop"]
    return {
        "seconds": round(t1 - t0, 1),
        "ticks": st["ticks"],
        "hz": round(st["ticks"] / (t1 - t0), 2),
        "p50_period_error_ms": st["since_start"]["p50_period_error_ms"],
        "p99_period_error_ms": st["since_start"]["p99_period_error_ms"],
        "max_period_error_ms": st["max_period_error_ms"],
        "overruns": st["overruns"],
        "late_5ms": st["late_5ms"],
        "server_cpu_cores": round((cpu1 - cpu0) / (t1 - t0), 3),
        "extra": extra,
    }


async def _wait_mode_after(srv: LiveServer, delay_s: float) -> str | None:
    """The loop's wait mode (spin or sleep) ``delay_s`` into a window."""
    await asyncio.sleep(delay_s)
    async with httpx.AsyncClient(timeout=5) as c:
        r = await c.get(srv.url + "/api/status", headers=srv.headers())
        return r.json()["loop"].get("wait")


def client_off_loop_cpu() -> None:
    """Keep the benchmark's own clients off CPU 0 (the loop's), where a real deployment's
    browsers would not be: they share the web process's CPU instead."""
    n = os.cpu_count() or 1
    if n >= 2:
        try:
            for tid in os.listdir("/proc/self/task"):
                os.sched_setaffinity(int(tid), set(range(1, n)))
        except OSError:
            pass


def machine_timer_baseline(seconds: float = 20.0, work_ms: float = 2.5,
                           spin: bool = False) -> dict:
    """What this machine does to a trivial 200 Hz loop: CPU 0, the loop's nice value, absolute
    deadlines, ``work_ms`` of busy work per tick, nothing else; waiting like the server's loop
    (``spin``: polling, see ``loop_wait.Waiter``). Ticks late > 5 ms here are the
    machine's (a virtual CPU preempted by its host), not the server's; ``late`` lists them
    as ``[monotonic time, ms]``."""
    from .loop_wait import Waiter

    n = os.cpu_count() or 1
    old = os.sched_getaffinity(0)
    if n >= 2:
        os.sched_setaffinity(0, {0})
    waiter = Waiter()
    try:
        dt, errs, late, k = 0.005, [], [], 0
        deadline = time.monotonic()
        while k < int(seconds / dt):
            start = waiter.wait(deadline, spin)
            errs.append(start - deadline)
            if start - deadline > 0.005:
                late.append([round(start, 4), round((start - deadline) * 1000.0, 2),
                             int(waiter.polled)])
            while time.monotonic() - start < work_ms / 1000.0:
                pass
            deadline += dt
            k += 1
    finally:
        os.sched_setaffinity(0, old)
    e = np.asarray(errs) * 1000.0
    p50, p99 = np.percentile(e, [50, 99])
    return {"seconds": seconds, "work_ms": work_ms, "wait": "spin" if spin else "sleep",
            "p50_period_error_ms": round(float(p50), 3),
            "p99_period_error_ms": round(float(p99), 3), "max_period_error_ms":
            round(float(e.max()), 3), "late_5ms": int((e > 5.0).sum()),
            "late_5ms_per_minute": round(float((e > 5.0).sum()) * 60.0 / seconds, 1),
            "late": late[-50:]}


def serve_loop(seconds: float = 60.0, viewers: int = 10, baseline_s: float = 15.0) -> dict:
    """The loop's period error and the server's CPU: idle baseline, then driving + viewers."""
    client_off_loop_cpu()
    with tempfile.TemporaryDirectory() as tmp, LiveServer(tmp) as srv:
        time.sleep(2.0)
        idle = _loop_window(srv, baseline_s)
        idle["extra"] = {"loop_wait": httpx.get(srv.url + "/api/status", timeout=5)
                         .json()["loop"].get("wait")}

        async def busy(sec: float) -> dict:
            stop = asyncio.Event()
            counts: list[int] = []
            tasks = [asyncio.create_task(_viewer(srv.ws_url, stop, counts))
                     for _ in range(viewers)]
            lat: list[float] = []
            wait = asyncio.create_task(_wait_mode_after(srv, 2.0))
            sent = await _drive(srv.ws_url, sec, lat, [])
            stop.set()
            await asyncio.gather(*tasks)
            return {"inputs_sent": sent, "loop_wait": await wait, "viewer_messages_per_s":
                    round(float(np.mean(counts)) / sec, 1) if counts else 0.0}

        driving = _loop_window(srv, seconds, busy)
        scene = httpx.get(srv.url + "/api/scene", timeout=5).json().get("stats")
    machine = machine_timer_baseline(baseline_s)
    return {"benchmark": "serve-loop", "viewers": viewers, "machine_baseline": machine,
            "idle_baseline": idle,
            "driving": driving, "scene": scene,
            "p99_ratio_driving_vs_idle": round(driving["p99_period_error_ms"]
                                               / max(idle["p99_period_error_ms"], 1e-3), 2),
            "target": "p99 period error <= 1 ms with one driver and 10 viewers"}


def serve_latency(seconds: float = 30.0, viewers: int = 10) -> dict:
    """Input-to-echo round trip with one driver and N viewers, against ping/pong."""
    client_off_loop_cpu()
    with tempfile.TemporaryDirectory() as tmp, LiveServer(tmp) as srv:
        time.sleep(2.0)

        async def go() -> tuple[list[float], list[float]]:
            stop = asyncio.Event()
            counts: list[int] = []
            tasks = [asyncio.create_task(_viewer(srv.ws_url, stop, counts))
                     for _ in range(viewers)]
            lat: list[float] = []
            pings: list[float] = []
            every: list[float] = []
            await _drive(srv.ws_url, seconds, lat, pings, every)
            stop.set()
            await asyncio.gather(*tasks)
            return lat, pings, every

        lat, pings, every = asyncio.run(go())
    la, pa, ea = np.asarray(lat), np.asarray(pings), np.asarray(every)

    def pct(a: np.ndarray) -> dict:
        if a.size == 0:
            return {"n": 0}
        p50, p99 = np.percentile(a, [50, 99])
        return {"n": int(a.size), "p50_ms": round(float(p50), 2), "p99_ms": round(float(p99), 2),
                "max_ms": round(float(a.max()), 2)}

    return {"benchmark": "serve-latency", "viewers": viewers, "state_hz": 50,
            "input_to_echo": pct(la), "every_input_to_first_state_with_it": pct(ea),
            "ping_pong_baseline": pct(pa),
            "target": "input-to-echo p99 <= 25 ms on loopback"}
