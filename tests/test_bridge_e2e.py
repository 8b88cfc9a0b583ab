"""The bridge end to end: a fake robot in its own process, real UDP on loopback.

The driver here is the loop's per-tick sequence (``bridge.bench.drive``: gait controller →
``send_joint_targets``/``send_velocity`` → ``step`` → ``link_status``) at 200 Hz.
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

from bridge_fuzz import fuzz_packet
from quadteleop.bridge.bench import (
    FakeRobotProcess,
    drive,
    forward_speed,
    kept_real_time,
    stand_then_walk,
    wait_for_link,
)
from quadteleop.bridge.protocol import (
    CMD_STAND,
    KIND_STATE,
    ST_STANDING,
    ST_WATCHDOG,
    JointCommand,
    PacketError,
    decode,
    encode,
)
from quadteleop.bridge.udp import UdpBackend, standing_targets

pytestmark = pytest.mark.e2e

STAND_S, WALK_S = 1.0, 4.0
WALK_FROM = round(STAND_S / 0.005)


@pytest.fixture(scope="module")
def sim_speed() -> float:
    """Forward speed (m/s) of v̂ = 0.5 on the embedded simulator, same driver and window."""
    from quadteleop.gait.controller import GaitController
    from quadteleop.sim.backend import PybulletBackend

    with PybulletBackend() as sim:
        sim.reset()
        log = drive(sim, stand_then_walk(0.5), STAND_S + WALK_S, GaitController("learned"),
                    realtime=False)
    return forward_speed(log, WALK_FROM)


def connect(fr: FakeRobotProcess, mode: str = "joint", timeout_s: float = 3.0) -> UdpBackend:
    """A backend to the fake robot, its link up (the robot answering, its watchdog off)."""
    b = UdpBackend("127.0.0.1", fr.port, mode=mode)
    if wait_for_link(b, timeout_s):
        return b
    b.close()
    raise AssertionError(f"link never came up: {b.link_status()}")


def walk(fr: FakeRobotProcess, mode: str = "joint", tries: int = 3):
    """Stand 1 s, walk v̂ = 0.5 for 4 s: (log, link status, kept real time).

    The machine is shared: a run in which the driver or the robot fell behind real time
    (a slower gait in wall time, or a stall read as a lost link) is walked again, up to
    ``tries`` runs; the last run is returned if none kept real time."""
    from quadteleop.gait.controller import GaitController

    b = connect(fr, mode)
    try:
        for _ in range(tries):
            b.reset()
            log = drive(b, stand_then_walk(0.5), STAND_S + WALK_S, GaitController("learned"))
            if kept_real_time(log, WALK_FROM):
                return log, b.link_status(), True
            warnings.warn("a walk fell behind real time (busy machine): walking again",
                          stacklevel=1)
        return log, b.link_status(), False
    finally:
        b.close()


def busy_skip(why: str) -> None:
    """Skip on a shared, overloaded developer machine; in CI (``CI`` set, a quiet machine of
    the same kind) the same condition fails, so CI never passes a bridge it did not drive."""
    if os.environ.get("CI"):
        pytest.fail(why)
    pytest.skip(why)


def require_real_time(real_time: bool, log) -> None:
    """Skip (with the figures) when the shared machine let no run keep 200 Hz real time: a
    gait slowed in wall time measures the machine, not the bridge."""
    if not real_time:
        n = len(log.t) - WALK_FROM - 1
        busy_skip(f"machine too busy for real time: {n} driver ticks took "
                    f"{log.tick_wall[-1] - log.tick_wall[WALK_FROM]:.2f} s, robot ticks "
                    f"{log.robot_seq[-1] - log.robot_seq[WALK_FROM]}, "
                    f"load {os.getloadavg()[0]:.1f}")


def test_round_trip_joint_mode_matches_the_simulator(sim_speed):
    with FakeRobotProcess("--mode", "joint") as fr:
        log, status, real_time = walk(fr)
        counts = fr.stop()
    require_real_time(real_time, log)
    speed = forward_speed(log, WALK_FROM)
    assert not log.fell and np.mean(log.ok[WALK_FROM:]) > 0.99
    assert status["rtt_ms"] < 5.0 and counts["accepted"] > 0.9 * len(log.t)
    assert abs(speed - sim_speed) / sim_speed < 0.10, (speed, sim_speed)


def test_velocity_mode_walks(sim_speed):
    with FakeRobotProcess("--mode", "velocity") as fr:
        log, status, real_time = walk(fr, "velocity")
        counts = fr.stop()
    require_real_time(real_time, log)
    speed = forward_speed(log, WALK_FROM)
    assert speed > 0.8 * sim_speed and not log.fell, (speed, sim_speed)
    assert status["tx"] < 0.3 * len(log.t)  # 50 Hz commands
    assert counts["watchdog"] is False or status["ok"]


def test_a_bad_link_still_walks_and_shows_in_the_statistics(sim_speed):
    with FakeRobotProcess("--loss", "0.05", "--delay", "20", "--jitter", "5",
                          "--seed", "3") as fr:
        log, status, real_time = walk(fr)
        assert fr.proc.poll() is None
        counts = fr.stop()
    assert counts is not None, "the fake robot exited cleanly with its counts"
    require_real_time(real_time, log)
    speed = forward_speed(log, WALK_FROM)
    assert speed > 0.8 * sim_speed and not log.fell, (speed, sim_speed)
    assert np.mean(log.ok[WALK_FROM:]) > 0.98
    assert 0.02 < status["loss"] < 0.10
    assert 0.03 < counts["lost_in"] / counts["rx"] < 0.08
    assert 35.0 < status["rtt_ms"] < 55.0 and status["rtt_p99_ms"] < 100.0
    assert status["jitter_ms"] > 0.5
    assert status["dropped"]["out_of_order"] > 0  # jitter reorders packets


def test_fake_robot_killed_then_restarted():
    from quadteleop.gait.controller import GaitController

    fr = FakeRobotProcess().start()
    port = fr.port
    b = connect(fr)
    ctl = GaitController("learned")
    try:
        drive(b, stand_then_walk(0.5, stand_s=0.2), 1.0, ctl)
        assert b.link_status()["ok"]
        fr.kill()
        t_kill = time.perf_counter()
        t_lost = None
        while time.perf_counter() - t_kill < 1.0 and t_lost is None:
            b.send_joint_targets(ctl.step(0.5, 0.0))
            b.step()
            if not b.link_status()["ok"]:
                t_lost = time.perf_counter()
            time.sleep(0.005)
        assert t_lost is not None and t_lost - t_kill < 0.150, "lost link within 150 ms"
        print(f"robot killed: link lost after {1000 * (t_lost - t_kill):.0f} ms")
        # a fresh listener on the robot's port: whatever the loop passes, no motion goes out
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ear:
            ear.bind(("127.0.0.1", port))
            ear.settimeout(0.05)
            drive(b, lambda t: (0.5, 0.0), 0.3, ctl)
            got = []
            try:
                while True:
                    got.append(decode(ear.recv(2048)))
            except TimeoutError:
                pass
        assert len(got) > 40
        assert all(isinstance(p, JointCommand) and p.flags & CMD_STAND for p in got)
        assert all(np.allclose(p.q, standing_targets(), atol=1e-6) for p in got)
        # restarted on the same port: the link comes back (the loop's gate then waits for
        # a fresh deadman press before any motion)
        with FakeRobotProcess(port=port) as fr2:
            log = drive(b, lambda t: (0.5, 0.0), 2.0, ctl)
            assert log.ok[-1] and b.link_status()["ok"]
            assert b.link_status()["rx"] > 0
            fr2.stop()
    finally:
        b.close()
        fr.kill()


DRIVER = textwrap.dedent("""
    import sys, time
    from quadteleop.bridge.bench import drive
    from quadteleop.bridge.udp import UdpBackend
    from quadteleop.gait.controller import GaitController
    b = UdpBackend("127.0.0.1", int(sys.argv[1]))
    print(b.local_address[1], flush=True)
    b.reset()
    drive(b, lambda t: (0.5, 0.0), 60.0, GaitController("learned"))
""")


def last_z(states) -> float:
    return states[-1].truth_pos[2]


def test_server_killed_the_robot_holds_standing_on_its_own():
    with FakeRobotProcess() as fr:
        drv = subprocess.Popen([sys.executable, "-c", DRIVER, str(fr.port)],
                               stdout=subprocess.PIPE, text=True, start_new_session=True)
        try:
            driver_port = int(drv.stdout.readline())
            time.sleep(3.0)  # standing up, then trotting
            os.kill(drv.pid, signal.SIGKILL)
            drv.wait(5)
            # the robot keeps answering the dead driver's address: listen there
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ear:
                ear.bind(("127.0.0.1", driver_port))
                ear.settimeout(0.05)
                got, t_end = [], time.monotonic() + 1.5
                while time.monotonic() < t_end:
                    try:
                        p = decode(ear.recv(2048))
                    except (TimeoutError, PacketError):
                        continue
                    if p.kind == KIND_STATE:
                        got.append(p)
        finally:
            if drv.poll() is None:
                drv.kill()
        counts = fr.stop()
    assert len(got) > 200
    assert len({p.echo_seq for p in got}) == 1, "no command after the kill"
    # hold_us: time since that last command reached the robot
    # (measured at send, a physics step after the tick's watchdog decision)
    for p in got:
        if p.status & ST_WATCHDOG:
            assert p.hold_us >= 95_000 and p.status & ST_STANDING, (p.hold_us, p.status)
        else:
            assert p.hold_us < 95_000 + 20_000, (p.hold_us, p.status)
    first = next(p for p in got if p.status & ST_WATCHDOG)
    print(f"driver killed: the robot's watchdog held it {first.hold_us / 1000:.1f} ms after "
          f"the last command; at the end z = {last_z(got):.3f} m")
    assert first.hold_us <= 100_000 + 10_000 or first is got[0], first.hold_us
    last = got[-1]
    assert last.truth_pos[2] > 0.15, "standing, not fallen"
    assert np.linalg.norm(last.truth_lin_vel[:2]) < 0.05, "stopped"
    assert counts["watchdog_engaged"] >= 1  # after the kill (it starts held)


def udp_socket_queue(port: int) -> tuple[int, int]:
    """(bytes waiting, datagrams dropped by the kernel) of the UDP socket bound to
    127.0.0.1:port, from /proc/net/udp (Linux)."""
    want = f"0100007F:{port:04X}"
    with open("/proc/net/udp") as fh:
        for line in fh.readlines()[1:]:
            f = line.split()
            if f[1] == want:
                return int(f[4].split(":")[1], 16), int(f[-1])
    raise LookupError(f"no UDP socket on 127.0.0.1:{port}")


def test_fuzzing_the_fake_robot():
    """100 000 random, truncated, replayed and bit-flipped datagrams to the robot's port:
    all dropped and counted; it keeps running and answers a real driver afterwards."""
    rng = random.Random(16)
    with FakeRobotProcess() as fr:
        addr = ("127.0.0.1", fr.port)
        q = tuple(standing_targets().tolist())
        valid = []
        n = 100_000
        kernel_drops = [udp_socket_queue(fr.port)[1]]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k in range(64):  # a real session first: the replays are of its packets
                valid.append(encode(JointCommand(77, k, time.time_ns() // 1000, q, 60.0, 1.0)))
                s.sendto(valid[-1], addr)
                time.sleep(0.001)
            t0 = time.perf_counter()
            for i in range(n):
                data = fuzz_packet(rng, valid, i, 200, 88)
                s.sendto(data, addr)
                if i % 100 == 99:  # wait while the robot's receive queue is filling up
                    while udp_socket_queue(fr.port)[0] > 64 * 1024:
                        time.sleep(0.001)
            elapsed = time.perf_counter() - t0
        time.sleep(0.3)
        kernel_drops.append(udp_socket_queue(fr.port)[1])
        assert fr.proc.poll() is None, "the fake robot survived"
        b = connect(fr)  # a new session once the fuzzer's went silent
        b.close()
        counts = fr.stop()
    assert fr.proc.returncode == 0
    assert elapsed < 60
    d = counts["dropped"]
    fuzz_rx = counts["rx"] - counts["accepted"]
    assert counts["accepted"] >= 64 + 1
    # every datagram reached the robot and was counted there
    assert kernel_drops[1] == kernel_drops[0] and fuzz_rx == n
    assert sum(d.values()) == fuzz_rx
    assert d["crc"] > 0 and d["truncated"] > 0 and d["bad_magic"] > 0
    assert d["duplicate"] + d["out_of_order"] + d["late"] > 0


def _speed_from_states(states: list[dict]) -> float:
    """Forward speed (m/s) over the last 60 % of a list of state messages (robot time)."""
    a, b = states[len(states) - round(0.6 * len(states))], states[-1]
    h = a["robot"]["yaw"]
    dx, dy = b["robot"]["x"] - a["robot"]["x"], b["robot"]["y"] - a["robot"]["y"]
    return (np.cos(h) * dx + np.sin(h) * dy) / (b["t"] - a["t"])


async def _walk_through(srv, d, seconds: float = 5.0, tries: int = 3) -> float:
    """Take control, stand, then v̂ = 0.5 with the deadman held; the forward speed (m/s).

    The machine is shared: a stall of the loop or the robot longer than 100 ms is a lost
    link, and the gate then rightly holds the robot until the deadman is pressed again. A
    walk so disturbed (a state with the link down or re-arm pending) is walked again."""
    await d.take()
    for _ in range(tries):
        await d.reset_robot()
        await d.stream(0.0, 0.0, False, 0.5)
        n = len(d.states)
        await d.stream(0.5, 0.0, True, seconds)
        walked = [s for _, s in d.states[n + 10:]]
        link = [(s["safety"].get("link") or {"ok": True}) for s in walked]
        if all(x["ok"] for x in link) and not any(s["safety"].get("rearm") for s in walked):
            break
        warnings.warn("walk disturbed by a lost link (busy machine): walking again",
                      stacklevel=1)
    else:
        busy_skip(f"machine too busy: every walk lost the link (load "
                    f"{os.getloadavg()[0]:.1f})")
    return _speed_from_states(walked)


def test_through_the_server_walk_kill_restart_rearm(tmp_path):
    """``quadteleop serve --backend udp://…`` driven by a WebSocket client: v̂ = 0.5 walks
    within 10 % of the same drive on ``--backend sim``, the link statistics are in the state
    and /api/status, a killed robot is reported within 150 ms with no motion sent, and a
    restarted one does not move until the deadman is released and pressed again."""
    import asyncio

    import httpx

    from live import LiveServer
    from wsclient import Driver

    with LiveServer(tmp_path / "sim", viser=False) as srv:
        async def on_sim():
            async with Driver(srv.ws_url) as d:
                speed = await _walk_through(srv, d)
                await d.control("release")
                return speed
        sim_speed = asyncio.run(on_sim())

    fr = FakeRobotProcess().start()
    port = fr.port

    def link(s: dict) -> dict:
        return s["safety"].get("link") or {}

    try:
        with LiveServer(tmp_path / "udp", "--backend", f"udp://127.0.0.1:{port}",
                        viser=False) as srv:
            async def go():
                async with Driver(srv.ws_url) as d:
                    await d.wait_for(lambda s: link(s).get("ok"), 5)
                    speed = await _walk_through(srv, d)
                    print(f"through the server: {speed:.3f} m/s, simulator {sim_speed:.3f}")
                    assert abs(speed - sim_speed) / sim_speed < 0.10, (speed, sim_speed)
                    st = httpx.get(srv.url + "/api/status", headers=srv.headers()).json()
                    assert st["link"]["ok"] and st["link"]["rtt_ms"] < 5.0
                    assert {"loss", "rtt_p99_ms", "jitter_ms", "dropped"} <= set(st["link"])
                    # the robot dies mid-walk
                    n = len(d.states)
                    fr.kill()
                    t_kill = time.monotonic()
                    walking = asyncio.create_task(d.stream(0.5, 0.0, True, 1.0))
                    lost = await d.wait_for(lambda s: not link(s).get("ok", True), 2, n)
                    t_lost = next(t for t, s in d.states[n:] if s is lost)
                    assert t_lost - t_kill < 0.150, f"lost link after {t_lost - t_kill:.3f} s"
                    print(f"server: robot killed, the page's state said so after "
                          f"{1000 * (t_lost - t_kill):.0f} ms: {lost['safety']['reason']}")
                    assert lost["raw"] == {"v": 0.0, "r": 0.0} and "link" in lost["safety"]["reason"]
                    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ear:
                        ear.bind(("127.0.0.1", port))
                        ear.setblocking(False)
                        await asyncio.sleep(0.3)
                        got = []
                        while True:
                            try:
                                got.append(decode(ear.recv(2048)))
                            except BlockingIOError:
                                break
                    await walking
                    assert len(got) > 30 and all(p.flags & CMD_STAND for p in got)
                    # restarted, the operator still holding the deadman: no motion
                    with FakeRobotProcess(port=port) as fr2:
                        holding = asyncio.create_task(d.stream(0.5, 0.0, True, 3.0))
                        n = len(d.states)
                        back = await d.wait_for(lambda s: link(s).get("ok"), 5, n)
                        await holding
                        after = [s for _, s in d.states[n:]]
                        i = after.index(back)
                        assert all(s["raw"] == {"v": 0.0, "r": 0.0} for s in after[i:])
                        assert "deadman" in after[-1]["safety"]["reason"]
                        x = [s["robot"]["x"] for s in after[i + 25:]]
                        assert max(x) - min(x) < 0.05, "stood still"
                        # release, press: it walks again
                        await d.stream(0.0, 0.0, False, 0.3)
                        n = len(d.states)
                        await d.stream(0.5, 0.0, True, 2.5)
                        assert d.state["robot"]["x"] - d.states[n][1]["robot"]["x"] > 0.1
                        await d.control("release")
                        fr2.stop()
            asyncio.run(go())
    finally:
        fr.kill()


@pytest.mark.benchmark
def test_bench_bridge_prints_its_figures(capsys):
    from quadteleop.bridge.cli import main

    assert main(["bench", "bridge", "--seconds", "2"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert 0 < out["rtt_ms"]["p50"] <= out["rtt_ms"]["p99"] < 50
    assert 0 < out["bridge_share_of_tick"] < 1 and 0 < out["sim_share_of_tick"] < 1
    assert out["link"]["dropped"]["crc"] == 0


def test_through_the_server_in_velocity_mode(tmp_path):
    """``--backend udp://…?mode=velocity``: the loop sends its filtered (v̂, r̂) at 50 Hz and
    the robot's own gait controller walks it."""
    import asyncio

    from live import LiveServer
    from wsclient import Driver

    with FakeRobotProcess("--mode", "velocity") as fr:
        spec = f"udp://127.0.0.1:{fr.port}?mode=velocity"
        with LiveServer(tmp_path, "--backend", spec, viser=False) as srv:
            async def go():
                async with Driver(srv.ws_url) as d:
                    await d.wait_for(lambda s: (s["safety"].get("link") or {}).get("ok"), 5)
                    speed = await _walk_through(srv, d, 4.0)
                    link = d.state["safety"]["link"]
                    await d.control("release")
                    return speed, link
            speed, link = asyncio.run(go())
        counts = fr.stop()
    assert speed > 0.15, speed
    assert link["mode"] == "velocity" and "velocity" in link["robot"]
    # 50 Hz of commands against 200 Hz of states
    assert 0.15 < link["tx"] / link["accepted"] < 0.4, link
    assert counts["dropped"]["kind"] == 0
