"""`quadteleop serve` for real: uvicorn on loopback, the loop process, WebSocket clients.

Issue 13's must-show points: drive, release, watchdog, e-stop, two clients, filter modes,
10 000 bad messages, token and origin, the viser scene.
"""

from __future__ import annotations

import asyncio
import json
import random
import subprocess
import sys
import time

import httpx
import pytest
import websockets

from live import LiveServer, free_port
from wsclient import Driver

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("serve")) as srv:
        yield srv


def run(coro):
    return asyncio.run(coro)


def status(srv) -> dict:
    return httpx.get(srv.url + "/api/status", headers=srv.headers(), timeout=5).json()


def test_drive_release_watchdog_estop(server):
    async def go():
        async with Driver(server.ws_url) as d:
            await d.take()
            await d.reset_robot()
            await d.stream(0.0, 0.0, False, 0.3)
            x0 = d.state["robot"]["x"]
            # v = 1 with the deadman held, at 100 Hz for 3 s
            await d.stream(1.0, 0.0, True, 3.0)
            await asyncio.sleep(0.05)
            dx = d.state["robot"]["x"] - x0
            assert dx >= 0.3, f"walked only {dx:.3f} m"
            # release the deadman: raw v is 0 in the first state that applied it
            n = len(d.states)
            rel = await d.input(1.0, 0.0, False)
            first = await d.wait_for(lambda s: s["echo"] and s["echo"]["seq"] >= rel, 2, n)
            assert first["raw"]["v"] == 0.0
            t_rel = time.monotonic()
            await d.stream(0.0, 0.0, False, 2.0)
            slow = [s for (t, s) in d.states[n:] if t - t_rel <= 2.0]
            assert abs(slow[-1]["robot"]["forward_speed"]) < 0.05, slow[-1]["robot"]
            # stop sending: the watchdog within 300 ms plus one state period
            await d.stream(0.5, 0.0, True, 0.5)
            n = len(d.states)
            t_last = time.monotonic()
            st = await d.wait_for(lambda s: s["safety"]["watchdog"], 2, n)
            t_dog = next(t for (t, s) in d.states[n:] if s is st)
            assert st["raw"] == {"v": 0.0, "r": 0.0}
            assert "watchdog" in st["safety"]["reason"]
            assert t_dog - t_last <= 0.300 + 0.020 + 0.030, f"watchdog after {t_dog - t_last:.3f} s"
            # e-stop while walking: filtered is zero in the first state after it
            await d.stream(1.0, 0.0, True, 1.5)
            n = len(d.states)
            await d.control("estop")
            st = await d.wait_for(lambda s: s["safety"]["estop"], 2, n)
            assert st["filtered"] == {"v": 0.0, "r": 0.0} and st["raw"] == {"v": 0.0, "r": 0.0}
            # inputs during the e-stop are refused with an error
            n_err = len(d.errors)
            await d.input(1.0, 0.0, True)
            await asyncio.sleep(0.2)
            assert any(e["code"] == "estopped" for e in d.errors[n_err:])
            await d.control("clear")
            await d.wait_for(lambda s: not s["safety"]["estop"], 2)
            await d.control("release")
    run(go())


def test_two_clients_and_a_forced_take_over(server):
    async def go():
        async with Driver(server.ws_url) as a, Driver(server.ws_url) as b:
            await a.take()
            await b.input(1.0, 0.0, True)
            await b.control("take")
            await asyncio.sleep(0.3)
            codes = [e["code"] for e in b.errors]
            assert "not_driver" in codes and "driver_busy" in codes
            assert a.state["driver"] == a.client_id and b.state["role"] == "viewer"
            await b.take(force=True)
            await asyncio.sleep(0.2)
            told = [m for m in a.others if m["type"] == "driver" and m["driver"] == b.client_id]
            assert told and told[-1]["previous"] == a.client_id and told[-1]["reason"] == "taken"
            # now a's inputs are refused, b's are applied
            n_err = len(a.errors)
            await a.input(0.2, 0.0, True)
            seq = await b.input(0.0, 0.0, False)
            await b.wait_for(lambda s: s["echo"] and s["echo"]["seq"] == seq, 2)
            await asyncio.sleep(0.1)
            assert any(e["code"] == "not_driver" for e in a.errors[n_err:])
        # b disconnected: it has released
        await asyncio.sleep(0.3)
        assert status(server)["driver"] is None
    run(go())


def _rise_time(states: list[dict], t_step: float) -> float:
    after = [s for s in states if s["t"] >= t_step]
    hit = next(s for s in after if s["filtered"]["v"] >= 0.9)
    return hit["t"] - t_step


def test_filter_modes_learned_rises_off_follows(server):
    async def go():
        async with Driver(server.ws_url) as d:
            await d.take()
            await d.reset_robot()
            await d.send({"type": "filter", "mode": "learned"})
            await d.stream(0.0, 0.0, True, 1.5)  # held at zero: the filter's window settles
            n = len(d.states)
            seq = await d.input(1.0, 0.0, True)
            await d.stream(1.0, 0.0, True, 2.0)
            step = await d.wait_for(lambda s: s["echo"] and s["echo"]["seq"] >= seq, 1, n)
            states = [s for (_, s) in d.states[n:]]
            assert step["filter"]["mode"] == "learned"
            rise = _rise_time(states, step["t"] - 0.02)
            assert rise >= 0.3, f"learned filter reached 90 % in {rise:.3f} s"
            await d.send({"type": "filter", "mode": "off"})
            await d.wait_for(lambda s: s["filter"]["mode"] == "off" and
                             not s["filter"].get("switching"), 3)
            n = len(d.states)
            await d.stream(0.4, -0.3, True, 0.5)
            await d.stream(-0.6, 0.5, True, 0.5)
            states = [s for (_, s) in d.states[n:]]
            assert len(states) > 20
            assert all(s["filtered"] == s["raw"] for s in states)
            await d.send({"type": "filter", "mode": "learned"})
            await d.reset_robot()
            await d.control("release")
    run(go())


def _bad_frames(n: int, rng: random.Random) -> list[str]:
    kinds = [
        lambda: "not json {" + str(rng.random()),
        lambda: '{"type":"input","seq":1,"v":NaN,"r":0,"deadman":true,"client_time":0}',
        lambda: '{"type":"input","seq":1,"v":Infinity,"r":0,"deadman":true,"client_time":0}',
        lambda: json.dumps({"type": "input", "seq": 1, "v": rng.uniform(1.01, 1e9), "r": 0,
                            "deadman": True, "client_time": 0}),
        lambda: json.dumps({"type": "input", "seq": "x", "v": 0, "r": 0, "deadman": True,
                            "client_time": 0}),
        lambda: json.dumps({"type": "input", "seq": 1, "v": [1], "r": {}, "deadman": "yes",
                            "client_time": 0}),
        lambda: json.dumps({"type": rng.choice(["move", "", "INPUT", None, 3])}),
        lambda: json.dumps({"type": "input", "v": 0.5}),
        lambda: json.dumps({"type": "control"}),
        lambda: json.dumps({"type": "filter", "mode": "warp"}),
        lambda: json.dumps([1, 2, 3]),
        lambda: "null",
    ]
    return [rng.choice(kinds)() for _ in range(n)]


def test_ten_thousand_bad_messages(server):
    """10 000 bad frames (5 sockets × 1990 at 300/s, under the rate limit, plus 50 oversized
    frames of 64 KiB), while another client drives."""

    async def flood(frames: list[str]) -> tuple[int, int]:
        async with Driver(server.ws_url) as c:
            t0 = time.monotonic()
            for k, f in enumerate(frames):
                await c.ws.send(f)
                await asyncio.sleep(max(0.0, t0 + (k + 1) / 300.0 - time.monotonic()))
            # every frame is answered; on a loaded machine the answers may trail the sends
            # (a fixed 0.5 s once saw 1535 of 1990 in), so wait for them, for 10 s at most
            deadline = time.monotonic() + 10.0
            while len(c.errors) < len(frames) and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            await asyncio.sleep(0.2)  # and nothing more than one answer a frame
            limited = sum(e["code"] == "rate_limited" for e in c.errors)
            return len(c.errors) - limited, limited

    async def oversized() -> int:
        closed = 0
        for _ in range(50):
            async with Driver(server.ws_url) as c:
                await c.ws.send("x" * 65536)
                try:
                    await asyncio.wait_for(c.ws.wait_closed(), 5)
                except TimeoutError:
                    pass
                if c.ws.close_code == 1009:
                    closed += 1
        return closed

    async def go():
        rng = random.Random(13)
        s0 = status(server)["loop"]
        t0 = time.monotonic()
        async with Driver(server.ws_url) as d:
            await d.take()
            await d.reset_robot()
            x0 = d.state["robot"]["x"]
            drive = asyncio.create_task(d.stream(0.6, 0.0, True, 8.0))
            batches = [_bad_frames(1990, rng) for _ in range(5)]
            results = await asyncio.gather(*(flood(b) for b in batches), oversized())
            last = await drive
            await d.wait_for(lambda s: s["echo"] and s["echo"]["seq"] == last, 2)
            dx = d.state["robot"]["x"] - x0
            driver_errors = list(d.errors)
            await d.reset_robot()
            await d.control("release")
        s1 = status(server)["loop"]
        hz = (s1["ticks"] - s0["ticks"]) / (time.monotonic() - t0)
        for answered, limited in results[:5]:
            assert answered == 1990 and limited == 0
        assert results[5] == 50
        assert hz >= 195.0, f"loop rate {hz:.1f} Hz"
        assert driver_errors == [] and dx > 0.3, (driver_errors, dx)
    run(go())
    assert status(server)["loop_alive"]


def test_rate_limit_drops_the_excess_with_one_error_a_second(server):
    async def go():
        async with Driver(server.ws_url) as c:
            for _ in range(1200):
                await c.ws.send('{"type":"control","action":"release"}')
            await asyncio.sleep(0.5)
            limited = [e for e in c.errors if e["code"] == "rate_limited"]
            answered = [e for e in c.errors if e["code"] == "not_driver"]
            assert len(limited) == 1
            assert 400 <= len(answered) <= 1000
    run(go())


def test_a_non_loopback_bind_without_a_token_refuses_to_start(tmp_path):
    env = {"QUADTELEOP_TOKEN": ""}
    import os
    proc = subprocess.run([sys.executable, "-m", "quadteleop", "serve", "--host", "0.0.0.0",
                           "--port", str(free_port()), "--data", str(tmp_path)],
                          capture_output=True, text=True, timeout=60, env={**os.environ, **env})
    assert proc.returncode != 0
    assert "token" in proc.stderr


def test_token_and_origin(tmp_path):
    with LiveServer(tmp_path, token="s3cret-token", viser=False) as srv:
        assert httpx.get(srv.url + "/api/status").status_code == 401
        assert httpx.get(srv.url + "/api/status",
                         headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert httpx.get(srv.url + "/api/status", headers=srv.headers()).status_code == 200

        async def go():
            bare = f"ws://127.0.0.1:{srv.port}/ws"
            async with websockets.connect(bare) as ws:
                with pytest.raises(websockets.ConnectionClosed):
                    await asyncio.wait_for(ws.recv(), 5)
                assert ws.close_code == 1008
            async with websockets.connect(bare + "?token=nope") as ws:
                with pytest.raises(websockets.ConnectionClosed):
                    await asyncio.wait_for(ws.recv(), 5)
                assert ws.close_code == 1008
            async with websockets.connect(srv.ws_url, origin="http://evil.example") as ws:
                with pytest.raises(websockets.ConnectionClosed):
                    await asyncio.wait_for(ws.recv(), 5)
                assert ws.close_code == 1008
            own = f"http://127.0.0.1:{srv.port}"
            async with Driver(srv.ws_url, origin=own) as d:
                await d.take()
                assert d.state["driver"] == d.client_id
        run(go())


def test_viser_serves_and_its_base_follows_the_robot(server):
    page = httpx.get(f"http://127.0.0.1:{server.viser_port}/", timeout=5)
    assert page.status_code == 200 and "<html" in page.text.lower()

    async def go():
        async with Driver(server.ws_url) as d:
            await d.take()
            await d.reset_robot()
            await d.stream(0.0, 0.0, False, 0.3)
            b0 = httpx.get(server.url + "/api/scene").json()["base_position"]
            await d.stream(1.0, 0.0, True, 2.5)
            await asyncio.sleep(0.2)
            b1 = httpx.get(server.url + "/api/scene").json()["base_position"]
            x = d.state["robot"]["x"]
            await d.reset_robot()
            await d.control("release")
            return b0, b1, x
    b0, b1, x = run(go())
    assert b1[0] - b0[0] > 0.2
    assert abs(b1[0] - x) < 0.1


def test_a_dead_loop_process_is_restarted_e_stopped(tmp_path):
    import os
    import signal

    with LiveServer(tmp_path, viser=False) as srv:
        pid = status(srv)["loop_pid"]
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 60
        st = status(srv)
        while time.monotonic() < deadline:
            st = status(srv)
            if st["loop_restarts"] == 1 and st["loop_alive"] and st["loop"].get("ticks", 0) > 0 \
                    and st["safety"].get("estop"):
                break
            time.sleep(0.2)
        assert st["loop_restarts"] == 1 and st["loop_pid"] != pid
        assert st["safety"]["estop"], "a restarted loop must hold the robot until cleared"


def test_the_loop_ends_when_the_web_process_is_killed(tmp_path):
    """kill -9 of the web process alone: its loop process must not run on as an orphan."""
    import os
    import signal

    with LiveServer(tmp_path, viser=False) as srv:
        pid = status(srv)["loop_pid"]
        os.kill(srv.proc.pid, signal.SIGKILL)
        srv.proc.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            try:  # reap it if it is ours (it is the server's child, so normally not)
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            raise AssertionError("the loop process outlived its web process by 10 s")
