"""Driving a backend at 200 Hz, a fake robot in its own process, and ``bench bridge``.

* :class:`FakeRobotProcess`: ``quadteleop fake-robot`` as a subprocess on a free port
  (it prints its address when its simulator is ready); ``kill()`` is kill -9.
* :func:`drive`: the loop's per-tick calls on absolute deadlines (gait controller, then
  ``send_joint_targets`` or ``send_velocity``, then ``step``), recording the robot's path,
  the link status and the wall time of the backend calls.
* :func:`forward_speed`: the mean forward speed (m/s) over the steady window (the last 60 %
  of the walk), from the displacement along the starting heading and the robot's own clock.
* :func:`run_bridge_bench`: the figures of ``quadteleop bench bridge``.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

STEADY_FRACTION = 0.6


class FakeRobotProcess:
    """A fake robot in its own process: ``with FakeRobotProcess(mode="joint") as fr: fr.port``."""

    def __init__(self, *args: str, port: int = 0, timeout_s: float = 30.0) -> None:
        self.cmd = [sys.executable, "-m", "quadteleop", "fake-robot",
                    "--listen", f"127.0.0.1:{port}", *args]
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen | None = None
        self.port = port
        self.output = ""

    def start(self) -> FakeRobotProcess:
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.output += line
            m = re.search(r"listening on [\d.]+:(\d+)", line)
            if m:
                self.port = int(m.group(1))
                return self
        self.kill()
        raise RuntimeError(f"fake robot did not start:\n{self.output}")

    def stop(self) -> dict | None:
        """SIGTERM, then its printed counts (None if it printed none)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.kill()
            out = ""
        self.output += out or ""
        m = re.search(r"fake-robot counts (\{.*\})", self.output)
        return json.loads(m.group(1)) if m else None

    def kill(self) -> None:
        """kill -9."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def __enter__(self) -> FakeRobotProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


@dataclass
class DriveLog:
    """Per tick: robot time (s), base x, y (m), yaw (rad), link ok, backend call time (s),
    the newest robot state's seq (-1 for the simulator), and the ticks that ran late."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    ok: list[bool] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    robot_seq: list[int] = field(default_factory=list)
    late_ticks: int = 0
    tick_wall: list[float] = field(default_factory=list)  # s since start, at each tick's end
    fell: bool = False


def drive(backend, command: Callable[[float], tuple[float, float]], seconds: float,
          controller=None, realtime: bool = True, log: DriveLog | None = None) -> DriveLog:
    """Run ``seconds`` of ticks: ``command(t) -> (v̂, r̂)`` at tick time t (s since start).

    In velocity mode (``backend.mode == "velocity"``) the command goes to ``send_velocity``;
    otherwise ``controller.step`` turns it into joint targets. ``realtime`` paces the ticks
    on absolute deadlines (needed for a remote robot); the simulator can run flat out.
    """
    log = log or DriveLog()
    dt = backend.control_dt
    velocity = getattr(backend, "mode", "joint") == "velocity"
    n = round(seconds / dt)
    t0 = time.perf_counter()
    for k in range(n):
        v, r = command(k * dt)
        q = None if velocity else controller.step(v, r, dt)
        c0 = time.perf_counter()
        if velocity:
            backend.send_velocity(v, r)
        else:
            backend.send_joint_targets(q)
        state = backend.step()
        status = backend.link_status() if hasattr(backend, "link_status") else {"ok": True}
        log.cost.append(time.perf_counter() - c0)
        log.t.append(state.t)
        log.x.append(float(state.base_pos[0]))
        log.y.append(float(state.base_pos[1]))
        log.yaw.append(float(state.base_rpy[2]))
        log.ok.append(bool(status["ok"]))
        log.robot_seq.append(getattr(getattr(backend, "newest", None), "seq", -1))
        log.tick_wall.append(time.perf_counter() - t0)
        log.fell = log.fell or state.fell
        if realtime:
            wait = t0 + (k + 1) * dt - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -dt:
                log.late_ticks += 1
    return log


def forward_speed(log: DriveLog, walk_from: int) -> float:
    """Mean forward speed (m/s) over the last 60 % of the ticks from ``walk_from``: the
    displacement along the heading at the window's start over the robot-time elapsed."""
    n = len(log.t) - walk_from
    a = walk_from + n - round(STEADY_FRACTION * n)
    b = len(log.t) - 1
    if b <= a or log.t[b] <= log.t[a]:
        return float("nan")
    h = log.yaw[a]
    dx, dy = log.x[b] - log.x[a], log.y[b] - log.y[a]
    return float((np.cos(h) * dx + np.sin(h) * dy) / (log.t[b] - log.t[a]))


def kept_real_time(log: DriveLog, walk_from: int = 0, share: float = 0.98) -> bool:
    """Whether a bridged run kept real time from tick ``walk_from`` on: the driver's ticks
    took at most 1/``share`` of their wall time (late ticks are caught up, so a few do not
    matter), and the robot sent at least ``share`` of a state per driver tick."""
    n = len(log.t) - walk_from
    wall = log.tick_wall[-1] - log.tick_wall[walk_from]
    robot_ticks = log.robot_seq[-1] - log.robot_seq[walk_from]
    return wall * share <= (n - 1) * 0.005 + 0.01 and robot_ticks >= share * (n - 1)


def stand_then_walk(v: float, r: float = 0.0, stand_s: float = 1.0):
    """A command function: stand ``stand_s`` seconds, then (v̂, r̂)."""
    return lambda t: (0.0, 0.0) if t < stand_s else (v, r)


def wait_for_link(backend, timeout_s: float = 3.0) -> bool:
    """Reset, then send standing commands at 200 Hz until ``link_status()`` is ok (the
    robot answers and its watchdog is off); False after ``timeout_s``."""
    backend.reset()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if backend.mode == "velocity":
            backend.send_velocity(0.0, 0.0)
        backend.send_joint_targets(backend.standing_q)
        backend.step()
        if backend.link_status()["ok"]:
            return True
        time.sleep(0.005)
    return False


def _ms(xs, q: float) -> float:
    return float(np.percentile(np.asarray(xs) * 1000.0, q)) if len(xs) else float("nan")


def run_bridge_bench(seconds: float = 10.0, mode: str = "joint", loss: float = 0.0,
                     delay_ms: float = 0.0, jitter_ms: float = 0.0) -> dict:
    """Walk v̂ = 0.5 for ``seconds`` through the bridge to a fake-robot process, and the same
    on the embedded simulator in this process, each at 200 Hz on absolute deadlines.

    Returns the bridge's round-trip times (network, and command to its first state), the
    wall time of one tick's backend calls (``send`` + ``step``) for both backends as a share
    of the 5 ms tick, and both forward speeds.
    """
    from quadteleop.bridge.udp import UdpBackend
    from quadteleop.gait.controller import GaitController
    from quadteleop.sim.backend import PybulletBackend

    cmd = stand_then_walk(0.5)
    total = 1.0 + seconds
    args = ["--mode", mode, "--loss", str(loss), "--delay", str(delay_ms),
            "--jitter", str(jitter_ms)]
    with FakeRobotProcess(*args) as fr:
        bridge = UdpBackend("127.0.0.1", fr.port, mode=mode)
        try:
            if not wait_for_link(bridge):
                raise RuntimeError(f"the fake robot never answered: {bridge.link_status()}")
            bridge.reset()
            blog = drive(bridge, cmd, total, GaitController("learned"))
            rtt = list(bridge._rtt)
            c2s = list(bridge._c2s)
            status = bridge.link_status()
        finally:
            bridge.close()
        robot = fr.stop()
    sim = PybulletBackend()
    try:
        sim.reset()
        slog = drive(sim, cmd, total, GaitController("learned"))
    finally:
        sim.close()
    walk_from = round(1.0 / 0.005)
    tick = 0.005
    out = {
        "seconds": seconds, "mode": mode, "impairment": {"loss": loss, "delay_ms": delay_ms,
                                                          "jitter_ms": jitter_ms},
        "rtt_ms": {"p50": _ms(rtt, 50), "p99": _ms(rtt, 99), "samples": len(rtt)},
        "cmd_to_state_ms": {"p50": _ms(c2s, 50), "p99": _ms(c2s, 99)},
        "bridge_tick_cost_ms": {"p50": _ms(blog.cost, 50), "p99": _ms(blog.cost, 99)},
        "sim_tick_cost_ms": {"p50": _ms(slog.cost, 50), "p99": _ms(slog.cost, 99)},
        "bridge_share_of_tick": _ms(blog.cost, 50) / 1000 / tick,
        "sim_share_of_tick": _ms(slog.cost, 50) / 1000 / tick,
        "bridge_forward_speed": forward_speed(blog, walk_from),
        "sim_forward_speed": forward_speed(slog, walk_from),
        "link": {k: status[k] for k in ("loss", "jitter_ms", "rx", "tx", "dropped")},
        "late_ticks": {"bridge": blog.late_ticks, "sim": slog.late_ticks},
        "robot": robot,
        "loadavg_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    return out
