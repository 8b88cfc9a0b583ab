"""Benchmarks of the viser scene: synthetic walking states and the cost of one update.

Example::

    >>> from quadteleop.app.scene_bench import scene_update_cost
    >>> scene_update_cost(300)["p99_ms"]      # doctest: +SKIP
"""

from __future__ import annotations

import math
import time

import numpy as np

from quadteleop.app.scene import RobotScene, free_port
from quadteleop.gait.controller import GaitController


def walking_states(n: int, dt: float = 1.0 / 30.0, v: float = 0.5, gait: str = "learned"):
    """``n`` synthetic state dicts of a robot trotting forwards (joints from the gait
    controller, base moving at 0.3 m/s): input for benchmarks, no physics."""
    ctl = GaitController(gait)
    steps = max(1, round(dt / 0.005))
    out = []
    for i in range(n):
        for _ in range(steps):
            q = ctl.step(v, 0.0)
        t = i * dt
        out.append({"t": t, "base_pos": [0.3 * t, 0.0, 0.26], "base_quat": [0, 0, 0, 1],
                    "joints": q.tolist(), "filtered": {"v": v, "r": 0.1 * math.sin(t)},
                    "robot": {"x": 0.3 * t, "y": 0.0, "yaw": 0.0}})
    return out


def _percentiles(seconds: list[float], prefix: str = "") -> dict:
    c = np.array(seconds) * 1e3
    return {f"{prefix}mean_ms": float(c.mean()), f"{prefix}p50_ms": float(np.percentile(c, 50)),
            f"{prefix}p99_ms": float(np.percentile(c, 99)), f"{prefix}max_ms": float(c.max())}


def scene_update_cost(n: int = 300, port: int | None = None, browsers: int = 0,
                      pace_hz: float | None = 30.0) -> dict:
    """Wall and CPU time (ms: mean, p50, p99, max) of one scene update over ``n`` walking
    states, posed on the calling thread at ``pace_hz`` (None: back to back).

    Starts a real :class:`RobotScene` on a free loopback port. With ``browsers`` > 0, that
    many headless Chromium pages (``/usr/bin/chromium``, via Playwright) watch the scene, so
    the cost includes moving their cameras; the sending itself happens on viser's event-loop
    thread, so ``process_cpu_pct`` (this process's CPU use over the run, % of one core) is
    the figure to compare with the web process's budget. Chromium renders WebGL in software
    here and competes for the cores, which inflates the wall times.
    """
    states = walking_states(n)
    scene = RobotScene(port=port or free_port(), rate_hz=pace_hz or 30.0)
    scene.start()
    scene._stop.set()  # pose synchronously here, not on the thread
    scene._thread.join(timeout=5.0)
    pw = browser = None
    try:
        if browsers:
            from playwright.sync_api import sync_playwright

            pw = sync_playwright().start()
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=[
                "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--no-first-run"])
            for _ in range(browsers):
                browser.new_page(viewport={"width": 640, "height": 420}).goto(scene.url)
            deadline = time.monotonic() + 60.0
            while len(scene.server.get_clients()) < browsers and time.monotonic() < deadline:
                time.sleep(0.1)
        wall, cpu = [], []
        c0, w0 = time.process_time(), time.monotonic()
        for s in states:
            t0, t1 = time.perf_counter(), time.thread_time()
            scene.pose(s)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - t1)
            if pace_hz:
                time.sleep(max(0.0, 1.0 / pace_hz - wall[-1]))
        span = time.monotonic() - w0
        out = {"updates": n, "browsers": len(scene.server.get_clients()),
               **_percentiles(wall), **_percentiles(cpu, "cpu_"),
               "process_cpu_pct": 100.0 * (time.process_time() - c0) / span,
               "errors": scene.stats["errors"]}
        return out
    finally:
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()
        scene.stop()
