"""How the loop waits for its deadlines (spin or sleep), the late-tick log, the stall probe."""

from __future__ import annotations

import asyncio
import shutil
import time

import httpx
import pytest

from live import LiveServer
from quadteleop.app.bench_probe import StallProbe, attribute
from quadteleop.app.loop_stats import LATE_KEPT, LoopStats
from quadteleop.app.loop_wait import Waiter
from quadteleop.app.settings import SYNTHETIC_DIR, Settings, SettingsError
from wsclient import Driver


class FakeClock:
    """Advances ``step`` a call."""

    def __init__(self, step: float) -> None:
        self.t, self.step, self.calls = 0.0, step, 0

    def __call__(self) -> float:
        self.calls += 1
        self.t += self.step
        return self.t


def test_spin_polls_the_clock_until_the_deadline() -> None:
    clock = FakeClock(0.0001)
    w = Waiter(clock)
    reached = w.wait(0.005, True)
    assert 0.005 <= reached < 0.0052
    assert clock.calls >= 49 and w.polled  # polled, never slept


def test_sleep_waits_in_one_sleep() -> None:
    w = Waiter()
    t0 = time.monotonic()
    reached = w.wait(t0 + 0.02, False)
    assert reached >= t0 + 0.02
    # a deadline already past returns at once, either way
    assert w.wait(0.0, False) > 0 and w.wait(0.0, True) > 0


def test_settings_refuse_an_unknown_wait_and_auto_stays_auto_on_two_cpus(monkeypatch) -> None:
    with pytest.raises(SettingsError, match="loop wait"):
        Settings(loop_wait="busy").check()
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    assert Settings().loop_wait_mode == "auto"
    monkeypatch.setattr("os.cpu_count", lambda: 1)
    assert Settings().loop_wait_mode == "sleep"  # one CPU: polling would starve the web
    assert Settings(loop_wait="spin").loop_wait_mode == "spin"


def test_a_wait_says_whether_it_polled_all_along() -> None:
    w = Waiter(FakeClock(0.0001))
    w.wait(0.001, True)
    assert w.polled
    w.wait(0.0, False)
    assert not w.polled


def test_late_ticks_are_logged_with_their_time_newest_last() -> None:
    s = LoopStats()
    for k in range(100):
        s.tick_start(10.0 + k * 0.005, 0.008 if k % 3 == 0 else 0.0001)
    late = s.summary()["late_recent"]
    assert s.late_5ms == 34 and len(late) == LATE_KEPT
    assert late[-1] == [round(10.0 + 99 * 0.005, 4), 8.0, 0]
    assert all(b[0] > a[0] for a, b in zip(late, late[1:]))
    s.reset()
    assert s.summary()["late_recent"] == []


def _probe(samples: list[tuple[float, int, int, int]]) -> StallProbe:
    p = StallProbe(0)
    p.samples, p.hz = samples, 100
    return p


def test_attribute_names_each_kind_of_stall() -> None:
    ms = 1_000_000
    # every 10 ms: (time, steal jiffies, run ns, run delay ns) of a loop that spins all along
    even = [(k * 0.01, 0, k * 10 * ms, 0) for k in range(100)]
    paused = [s for s in even if not 0.40 < s[0] < 0.46]  # the probe stopped 60 ms too
    # 30 ms neither running nor queued (run time stands still from 0.70 to 0.73)
    stopped = [(t, 0, min(t, 0.70) * 1e9 + max(0.0, t - 0.73) * 1e9, 0) for t, *_ in even]
    guest = [(t, 0, r - (30 * ms if t >= 0.73 else 0), 30 * ms if t >= 0.73 else 0)
             for t, _, r, _ in even]  # 30 ms on the runqueue instead of running
    steal = [(t, 2 if t >= 0.7 else 0, r, 0) for t, _, r, _ in even]
    assert attribute(_probe(paused), [[0.46, 55.0]])["by_verdict"]["vm_pause"] == 1
    out = attribute(_probe(stopped), [[0.735, 28.0]])
    assert out["by_verdict"]["vcpu_stopped"] == 1 and out["machine"] == 1, out
    # a sleeping loop's lost time is its sleep: no verdict from it
    assert attribute(_probe(stopped), [[0.735, 28.0]], spinning=False)["loop_own"] == 1
    assert attribute(_probe(stopped), [[0.735, 28.0, 0]])["loop_own"] == 1
    assert attribute(_probe(stopped), [[0.735, 28.0, 1]], spinning=False)["machine"] == 1
    assert attribute(_probe(guest), [[0.735, 28.0]])["by_verdict"]["guest"] == 1
    assert attribute(_probe(steal), [[0.72, 18.0]])["by_verdict"]["host_steal"] == 1
    quiet = attribute(_probe(even), [[0.5, 7.0]])
    assert quiet["by_verdict"]["unexplained"] == 1 and quiet["loop_own"] == 1
    assert quiet["ticks"][0]["probe_stopped_ms"] == 0.0 and quiet["ticks"][0]["lost_ms"] == 0.0


def test_the_probe_samples_a_real_process() -> None:
    import os

    p = StallProbe(os.getpid(), period_s=0.005).start()
    time.sleep(0.2)
    p.stop()
    assert len(p.samples) >= 10
    assert all(b[0] > a[0] and b[2] >= a[2] and b[3] >= a[3]
               for a, b in zip(p.samples, p.samples[1:]))


# -- the server: auto spins while the robot is driven or a job runs ---------------------------
async def _wait_mode(d: Driver, mode: str, timeout: float = 5.0) -> dict:
    return await d.wait_for(lambda s: s["loop"].get("wait") == mode, timeout, len(d.states))


@pytest.mark.e2e
def test_auto_spins_while_a_job_runs_and_sleeps_otherwise(tmp_path) -> None:
    data = tmp_path / "data"
    (data / "pairs").mkdir(parents=True)
    pid = "p-20261215-000000-000000"
    shutil.copy(SYNTHETIC_DIR / "pair_000_to_max.csv", data / "pairs" / f"{pid}.csv")
    shutil.copy(SYNTHETIC_DIR / "pair_000_to_max.csv.json", data / "pairs" / f"{pid}.csv.json")

    async def go(srv: LiveServer) -> None:
        async with Driver(srv.ws_url) as d:
            await _wait_mode(d, "sleep")  # nobody drives: the loop idles between ticks
            await d.take()
            await d.stream(0.5, 0.0, True, seconds=0.5)
            # driving alone: still asleep between ticks (a browser here needs CPU 0 too)
            assert {s["loop"]["wait"] for _, s in d.states[-10:]} == {"sleep"}
            async with httpx.AsyncClient(base_url=srv.url, timeout=30) as c:
                r = await c.post("/api/train", json={"pairs": "all", "include_synthetic": False,
                                                     "max_epochs": 400, "activate": "manual"})
                assert r.status_code in (200, 201, 202), r.text
                job = r.json()["job"]
                await _wait_mode(d, "spin", 10.0)  # a job runs: the loop polls
                assert (await c.get(f"/api/train/{job}")).json()["state"] == "running"
                await c.delete(f"/api/train/{job}")
            await _wait_mode(d, "sleep")  # and sleeps again once it ended

    with LiveServer(data, viser=False) as srv:
        asyncio.run(go(srv))


@pytest.mark.e2e
def test_spin_polls_whenever_asked(tmp_path) -> None:
    async def go(srv: LiveServer) -> None:
        async with Driver(srv.ws_url) as d:
            await _wait_mode(d, "spin")
            st = (await asyncio.to_thread(httpx.get, srv.url + "/api/status")).json()["loop"]
            assert st["wait"] == "spin"

    with LiveServer(tmp_path, "--loop-wait", "spin", viser=False) as srv:
        asyncio.run(go(srv))
